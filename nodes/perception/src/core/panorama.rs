//! Panorama preprocessing (SPEC §9): a 360° RGB8 or Mono8 image → the grayscale working
//! image (default 256×64) rotated to a common heading.
//!
//! # Geometry
//!
//! The convention of `aifnav_messages`' `PanoramaHeader`: the **centre** of input column `c`
//! of a `W`-column panorama looks at azimuth `φ + 2π·c/W` (counter-clockwise,
//! [`ColumnDirection::CounterClockwise`]), with `φ = yaw + column0_offset`: `yaw` is the
//! direction of column 0's centre in the odometry frame, i.e. the believed robot yaw plus
//! the camera's mount yaw (pass the header's `heading` with `column0_offset = 0`, or the
//! robot yaw with `column0_offset` = mount yaw). Column `c` covers the azimuths within
//! half a column of its centre. [`ColumnDirection::Clockwise`] (a camera-style image,
//! left to right = turning right) puts the centre of column `c` at `φ − 2π·c/W`.
//! The centre of output column `u` of the `Wo`-column working image looks at *world*
//! azimuth `2π·u/Wo`: column 0 looks at world angle 0 whatever the robot's yaw, so one
//! place gives the same working image from every heading. Rows are not rotated: row 0 is
//! the top, output row `v` covers input rows `[v·H/Ho, (v+1)·H/Ho)`.
//!
//! # Pixels
//!
//! Gray = `0.2125·R + 0.7154·G + 0.0721·B` on values scaled to [0, 1] (scikit-image's
//! `rgb2gray`); Mono8 is `v/255`. The resize is area averaging: each output pixel is the
//! mean of the input area (azimuth interval × rows) it covers, fractional pixels weighted
//! by their overlap, the azimuth wrapping around. Any yaw is handled exactly, sub-column
//! rotations included. (For an integer factor `k` and `yaw = −π/W`, the output column
//! intervals coincide with blocks of `k` input columns: that is
//! `skimage.transform.downscale_local_mean`, which the fixture test checks.)
//! The working image is quantised to 8 bits (`round(255·gray)`) for storage and the SSIM
//! kernel; the float version stays available via [`Preprocessor::working`].

use std::f64::consts::TAU;

use crate::core::error::{PerceptionError, Result};
use crate::core::gray::{GrayImage, checked_len};

/// Pixel layout of a panorama buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// 3 bytes per pixel, R, G, B.
    Rgb8,
    /// 1 byte per pixel.
    Mono8,
}

impl PixelFormat {
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Mono8 => 1,
        }
    }
}

/// A borrowed panorama: `data` is row-major, `width × height × channels` bytes, no
/// padding.
#[derive(Debug, Clone, Copy)]
pub struct PanoramaRef<'a> {
    pub data: &'a [u8],
    pub width: usize,
    pub height: usize,
    pub format: PixelFormat,
}

impl<'a> PanoramaRef<'a> {
    /// Checks that `data.len() == width × height × channels`; the error names both.
    pub fn new(data: &'a [u8], width: usize, height: usize, format: PixelFormat) -> Result<Self> {
        let p = PanoramaRef {
            data,
            width,
            height,
            format,
        };
        p.validate()?;
        Ok(p)
    }

    fn validate(&self) -> Result<()> {
        let channels = self.format.channels();
        let expected = checked_len(self.width, self.height, channels)?;
        if self.data.len() != expected {
            return Err(PerceptionError::BufferLength {
                expected,
                actual: self.data.len(),
                width: self.width,
                height: self.height,
                channels,
            });
        }
        Ok(())
    }
}

/// Which way the column index turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColumnDirection {
    /// Increasing columns look further counter-clockwise (to the left).
    #[default]
    CounterClockwise,
    /// Increasing columns look further clockwise (an equirectangular image seen from
    /// inside: left to right = turning right).
    Clockwise,
}

/// Preprocessing parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanoramaConfig {
    /// Working width (columns over 360°), default 256.
    pub out_width: usize,
    /// Working height, default 64.
    pub out_height: usize,
    pub direction: ColumnDirection,
    /// Azimuth of the edge of input column 0 relative to the robot's heading, radians
    /// (camera mount yaw), default 0.
    pub column0_offset: f64,
}

impl Default for PanoramaConfig {
    fn default() -> Self {
        Self {
            out_width: 256,
            out_height: 64,
            direction: ColumnDirection::CounterClockwise,
            column0_offset: 0.0,
        }
    }
}

/// Sparse resampling weights: output `k` = Σ `w[t]·in[idx[t]]` for `t ∈ start[k]..start[k+1]`.
#[derive(Debug, Clone, Default)]
struct Weights {
    start: Vec<usize>,
    idx: Vec<usize>,
    w: Vec<f32>,
}

impl Weights {
    /// Area weights of `out_len` intervals `[x0(k), x0(k) + in_len/out_len)` over input
    /// pixels `[c, c+1)`, indices modulo `in_len` (the azimuth wraps around).
    fn circular_area(&mut self, in_len: usize, out_len: usize, x0: impl Fn(usize) -> f64) {
        self.start.clear();
        self.idx.clear();
        self.w.clear();
        let n = in_len as f64;
        let len = n / out_len as f64;
        for k in 0..out_len {
            self.start.push(self.idx.len());
            let mut lo = x0(k).rem_euclid(n);
            if lo >= n {
                lo = 0.0; // rem_euclid of a tiny negative number rounds up to n
            }
            let hi = lo + len;
            let mut c = lo.floor();
            let mut acc = 0.0f64;
            let first = self.idx.len();
            while c < hi {
                let overlap = (c + 1.0).min(hi) - c.max(lo);
                if overlap > 1e-9 {
                    self.idx.push((c as usize) % in_len);
                    self.w.push(overlap as f32);
                    acc += overlap;
                }
                c += 1.0;
            }
            // Normalise: the weights sum to 1 whatever the rounding above.
            let inv = (1.0 / acc) as f32;
            for w in &mut self.w[first..] {
                *w *= inv;
            }
        }
        self.start.push(self.idx.len());
    }

    fn taps(&self, k: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let r = self.start[k]..self.start[k + 1];
        self.idx[r.clone()]
            .iter()
            .copied()
            .zip(self.w[r].iter().copied())
    }
}

/// Turns panoramas into working images. Keeps its buffers between calls.
#[derive(Debug, Clone)]
pub struct Preprocessor {
    cfg: PanoramaConfig,
    gray_row: Vec<f32>,
    /// Vertically averaged rows, `out_height × in_width`.
    vacc: Vec<f32>,
    /// Result in [0, 1], `out_height × out_width`.
    work: Vec<f32>,
    hw: Weights,
}

impl Preprocessor {
    /// Checks the config: working size at least 7×7 (the SSIM window), finite offset.
    pub fn new(cfg: PanoramaConfig) -> Result<Self> {
        if cfg.out_width < crate::core::ssim::WIN || cfg.out_height < crate::core::ssim::WIN {
            return Err(PerceptionError::TooSmall {
                width: cfg.out_width,
                height: cfg.out_height,
                window: crate::core::ssim::WIN,
            });
        }
        checked_len(cfg.out_width, cfg.out_height, 1)?;
        if !cfg.column0_offset.is_finite() {
            return Err(PerceptionError::param(
                "column0_offset",
                cfg.column0_offset,
                "must be finite",
            ));
        }
        Ok(Self {
            cfg,
            gray_row: Vec::new(),
            vacc: Vec::new(),
            work: Vec::new(),
            hw: Weights::default(),
        })
    }

    pub fn config(&self) -> &PanoramaConfig {
        &self.cfg
    }

    /// Preprocesses `pano` seen with believed robot yaw `yaw` (radians, odometry frame)
    /// into a new working image.
    pub fn process(&mut self, pano: PanoramaRef<'_>, yaw: f64) -> Result<GrayImage> {
        let mut out = GrayImage::filled(self.cfg.out_width, self.cfg.out_height, 0)?;
        self.process_into(pano, yaw, &mut out)?;
        Ok(out)
    }

    /// As [`Self::process`], writing into `out` (resized to the working size if needed;
    /// no allocation once the buffers have grown).
    pub fn process_into(
        &mut self,
        pano: PanoramaRef<'_>,
        yaw: f64,
        out: &mut GrayImage,
    ) -> Result<()> {
        pano.validate()?;
        if !yaw.is_finite() {
            return Err(PerceptionError::param("yaw", yaw, "must be finite"));
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has just reported AVX2.
            #[allow(unsafe_code)]
            return unsafe { self.resample_avx2(pano, yaw, out) };
        }
        self.resample(pano, yaw, out)
    }

    /// [`Self::resample`] compiled for AVX2 (the same f32 operations in the same order:
    /// the same pixels bit for bit).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn resample_avx2(
        &mut self,
        pano: PanoramaRef<'_>,
        yaw: f64,
        out: &mut GrayImage,
    ) -> Result<()> {
        self.resample(pano, yaw, out)
    }

    /// The resampling of a validated panorama.
    #[inline(always)]
    fn resample(&mut self, pano: PanoramaRef<'_>, yaw: f64, out: &mut GrayImage) -> Result<()> {
        let (w, h) = (pano.width, pano.height);
        let (wo, ho) = (self.cfg.out_width, self.cfg.out_height);

        // Horizontal weights (azimuth, circular, rotated by the yaw). Output column u
        // covers the world azimuths (u ± ½)·step; input column c covers pixel-edge
        // coordinates [c, c+1), i.e. centre c + ½ at azimuth φ ± 2πc/W.
        let phi = yaw + self.cfg.column0_offset;
        let scale = w as f64 / TAU;
        let step = TAU / wo as f64;
        match self.cfg.direction {
            ColumnDirection::CounterClockwise => self
                .hw
                .circular_area(w, wo, |u| ((u as f64 - 0.5) * step - phi) * scale + 0.5),
            ColumnDirection::Clockwise => self
                .hw
                .circular_area(w, wo, |u| -((u as f64 + 0.5) * step - phi) * scale + 0.5),
        }

        // Gray rows, accumulated straight into the output rows they overlap.
        self.gray_row.resize(w, 0.0);
        self.vacc.clear();
        self.vacc.resize(ho * w, 0.0);
        let ch = pano.format.channels();
        for r in 0..h {
            let src = &pano.data[r * w * ch..(r + 1) * w * ch];
            match pano.format {
                PixelFormat::Rgb8 => {
                    for (g, p) in self.gray_row.iter_mut().zip(src.chunks_exact(3)) {
                        *g = (0.2125 * f32::from(p[0])
                            + 0.7154 * f32::from(p[1])
                            + 0.0721 * f32::from(p[2]))
                            * (1.0 / 255.0);
                    }
                }
                PixelFormat::Mono8 => {
                    for (g, &p) in self.gray_row.iter_mut().zip(src) {
                        *g = f32::from(p) * (1.0 / 255.0);
                    }
                }
            }
            // Output row v covers input rows [v·h/ho, (v+1)·h/ho): row r feeds the rows
            // it overlaps, with weight overlap/(h/ho) = (integer overlap in 1/ho units)/h.
            let (v_first, v_last) = (r * ho / h, (((r + 1) * ho).div_ceil(h) - 1).min(ho - 1));
            for v in v_first..=v_last {
                let overlap = ((r + 1) * ho).min((v + 1) * h) - (r * ho).max(v * h);
                let wt = overlap as f32 / h as f32;
                let dst = &mut self.vacc[v * w..(v + 1) * w];
                for (d, &g) in dst.iter_mut().zip(&self.gray_row) {
                    *d += wt * g;
                }
            }
        }

        // Horizontal (rotating) pass.
        self.work.clear();
        self.work.resize(ho * wo, 0.0);
        for v in 0..ho {
            let src = &self.vacc[v * w..(v + 1) * w];
            let dst = &mut self.work[v * wo..(v + 1) * wo];
            for (u, d) in dst.iter_mut().enumerate() {
                *d = self.hw.taps(u).map(|(c, wt)| wt * src[c]).sum();
            }
        }

        if out.width() != wo || out.height() != ho {
            *out = GrayImage::filled(wo, ho, 0)?;
        }
        for (o, &g) in out.pixels_mut().iter_mut().zip(&self.work) {
            *o = (g * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
        }
        Ok(())
    }

    /// The last working image before quantisation, row-major, values in [0, 1].
    pub fn working(&self) -> &[f32] {
        &self.work
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A world seen from one place: intensity per (world azimuth, row), piecewise constant
    /// over `bins` equal azimuth bins, RGB.
    fn world(theta: f64, row: usize, bins: usize) -> [u8; 3] {
        let b = ((theta.rem_euclid(TAU) / TAU) * bins as f64) as usize % bins;
        let x = (b * 37 + row * 11) % 251;
        [
            (x as u8).wrapping_mul(3),
            ((b * 5) % 256) as u8,
            ((row * 9 + b) % 256) as u8,
        ]
    }

    /// Renders the world for a robot at `yaw`: column `c`'s centre looks at
    /// `yaw + dir·2πc/W`.
    fn render(w: usize, h: usize, yaw: f64, dir: ColumnDirection, bins: usize) -> Vec<u8> {
        let mut data = Vec::with_capacity(w * h * 3);
        for r in 0..h {
            for c in 0..w {
                let a = TAU * c as f64 / w as f64;
                let theta = match dir {
                    ColumnDirection::CounterClockwise => yaw + a,
                    ColumnDirection::Clockwise => yaw - a,
                };
                // Sampled a quarter column (counter-clockwise) off the centre: centres
                // of whole-column yaws fall on the world's bin borders, where rounding
                // would pick either bin. The same world offset for both directions keeps
                // the clockwise render the exact mirror of the counter-clockwise one.
                let quarter = 0.25 * TAU / w as f64;
                data.extend_from_slice(&world(theta + quarter, r, bins));
            }
        }
        data
    }

    /// The AVX2 build of the resampling gives the portable build's working image bit for
    /// bit, for both pixel formats, both column directions, down- and upsampling.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_build_resamples_bit_for_bit_alike() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("this CPU has no AVX2: nothing to compare");
            return;
        }
        for (w, h, out_width, out_height, dir, mono) in [
            (512, 128, 256, 64, ColumnDirection::CounterClockwise, false),
            (1000, 90, 256, 64, ColumnDirection::Clockwise, false),
            (333, 61, 256, 64, ColumnDirection::CounterClockwise, true),
            (100, 20, 256, 64, ColumnDirection::Clockwise, true),
        ] {
            let rgb = render(w, h, 0.3, dir, 29);
            let data: Vec<u8> = if mono {
                rgb.chunks_exact(3).map(|p| p[0] ^ p[1]).collect()
            } else {
                rgb
            };
            let format = if mono {
                PixelFormat::Mono8
            } else {
                PixelFormat::Rgb8
            };
            let pano = PanoramaRef::new(&data, w, h, format).unwrap();
            let cfg = PanoramaConfig {
                out_width,
                out_height,
                direction: dir,
                ..PanoramaConfig::default()
            };
            let (mut a, mut b) = (
                Preprocessor::new(cfg).unwrap(),
                Preprocessor::new(cfg).unwrap(),
            );
            let (mut ia, mut ib) = (
                GrayImage::filled(1, 1, 0).unwrap(),
                GrayImage::filled(1, 1, 0).unwrap(),
            );
            for yaw in [0.0, 1.234, -2.5] {
                a.resample(pano, yaw, &mut ia).unwrap();
                // SAFETY: AVX2 was detected above.
                #[allow(unsafe_code)]
                unsafe { b.resample_avx2(pano, yaw, &mut ib) }.unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(a.working()), bits(b.working()), "{w}x{h} yaw {yaw}");
                assert_eq!(ia, ib);
                assert!(a.working().iter().any(|&x| x > 0.05));
            }
        }
    }

    #[test]
    fn wrong_buffer_length_is_a_typed_error_naming_both_numbers() {
        let mut p = Preprocessor::new(PanoramaConfig::default()).unwrap();
        let data = vec![0u8; 100 * 20 * 3 - 1];
        let pano = PanoramaRef {
            data: &data,
            width: 100,
            height: 20,
            format: PixelFormat::Rgb8,
        };
        let e = p.process(pano, 0.0).unwrap_err();
        assert_eq!(
            e,
            PerceptionError::BufferLength {
                expected: 6000,
                actual: 5999,
                width: 100,
                height: 20,
                channels: 3
            }
        );
        let msg = e.to_string();
        assert!(msg.contains("5999") && msg.contains("6000"), "{msg}");
        assert!(PanoramaRef::new(&data, 0, 20, PixelFormat::Mono8).is_err());
        assert!(PanoramaRef::new(&data, usize::MAX, 2, PixelFormat::Rgb8).is_err());
        let ok = vec![0u8; 64];
        assert!(
            p.process(
                PanoramaRef::new(&ok, 8, 8, PixelFormat::Mono8).unwrap(),
                f64::NAN
            )
            .is_err()
        );
    }

    #[test]
    fn rotation_puts_the_same_world_direction_in_column_zero() {
        let (w, h) = (1024, 96);
        let cfg = PanoramaConfig::default();
        let mut p = Preprocessor::new(cfg).unwrap();
        let mut reference: Option<(GrayImage, Vec<f32>)> = None;
        // Yaws that are whole input columns: the two renders are exact column rolls.
        for k in [0i64, 37, -300, 511, 1023] {
            let yaw = TAU * k as f64 / w as f64;
            let data = render(w, h, yaw, ColumnDirection::CounterClockwise, 512);
            let img = p
                .process(
                    PanoramaRef::new(&data, w, h, PixelFormat::Rgb8).unwrap(),
                    yaw,
                )
                .unwrap();
            let work = p.working().to_vec();
            match &reference {
                None => reference = Some((img, work)),
                Some((ri, rw)) => {
                    let max = rw
                        .iter()
                        .zip(&work)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f32::max);
                    assert!(max < 1e-5, "yaw step {k}: max diff {max}");
                    let maxu8 = ri
                        .pixels()
                        .iter()
                        .zip(img.pixels())
                        .map(|(&a, &b)| a.abs_diff(b))
                        .max();
                    assert!(maxu8 <= Some(1));
                }
            }
        }
        // The raw (unrotated) inputs of two yaws really differ.
        let a = render(w, h, 0.0, ColumnDirection::CounterClockwise, 512);
        let b = render(w, h, 1.0, ColumnDirection::CounterClockwise, 512);
        assert_ne!(a, b);
    }

    #[test]
    fn arbitrary_yaws_give_nearly_the_same_image() {
        // Smooth world (few bins), yaws that are not whole columns.
        let (w, h) = (720, 64);
        let mut p = Preprocessor::new(PanoramaConfig::default()).unwrap();
        let render_at = |p: &mut Preprocessor, yaw: f64| {
            let data = render(w, h, yaw, ColumnDirection::CounterClockwise, 64);
            p.process(
                PanoramaRef::new(&data, w, h, PixelFormat::Rgb8).unwrap(),
                yaw,
            )
            .unwrap()
        };
        let a = render_at(&mut p, 0.0);
        let b = render_at(&mut p, 1.2345);
        let c = render_at(&mut p, -2.9);
        let sab = crate::core::ssim::ssim(&a, &b).unwrap();
        let sac = crate::core::ssim::ssim(&a, &c).unwrap();
        assert!(sab > 0.9 && sac > 0.9, "{sab} {sac}");
        // Without the rotation the same pair would not match.
        let raw = crate::core::ssim::ssim(&a, &b.rolled(40)).unwrap();
        assert!(raw < sab, "{raw}");
    }

    #[test]
    fn marker_at_world_angle_zero_lands_in_column_zero() {
        // Bright world sector [−π/256, π/256) (output column 0), dark elsewhere.
        let (w, h) = (2048, 16);
        let cfg = PanoramaConfig {
            out_width: 256,
            out_height: 8,
            ..PanoramaConfig::default()
        };
        let mut p = Preprocessor::new(cfg).unwrap();
        for yaw in [0.0, 0.7, -2.0, 3.1] {
            let mut data = vec![0u8; w * h];
            for r in 0..h {
                for c in 0..w {
                    let theta = (yaw + TAU * c as f64 / w as f64 + PI / 256.0).rem_euclid(TAU);
                    if theta < TAU / 256.0 {
                        data[r * w + c] = 255;
                    }
                }
            }
            let img = p
                .process(
                    PanoramaRef::new(&data, w, h, PixelFormat::Mono8).unwrap(),
                    yaw,
                )
                .unwrap();
            let row = img.row(3);
            assert!(row[0] >= 190, "yaw {yaw}: {:?}", &row[..3]);
            assert!(row[1] <= 64 && row[255] <= 64, "yaw {yaw}: {:?}", &row[..3]);
        }
    }

    #[test]
    fn clockwise_layout_and_mount_offset() {
        let (w, h) = (512, 32);
        let yaw = TAU * 100.0 / w as f64;
        let ccw = render(w, h, yaw, ColumnDirection::CounterClockwise, 256);
        let cw = render(w, h, yaw, ColumnDirection::Clockwise, 256);
        let mut p1 = Preprocessor::new(PanoramaConfig::default()).unwrap();
        let mut p2 = Preprocessor::new(PanoramaConfig {
            direction: ColumnDirection::Clockwise,
            ..PanoramaConfig::default()
        })
        .unwrap();
        let a = p1
            .process(
                PanoramaRef::new(&ccw, w, h, PixelFormat::Rgb8).unwrap(),
                yaw,
            )
            .unwrap();
        let b = p2
            .process(PanoramaRef::new(&cw, w, h, PixelFormat::Rgb8).unwrap(), yaw)
            .unwrap();
        let d = a
            .pixels()
            .iter()
            .zip(b.pixels())
            .map(|(&x, &y)| x.abs_diff(y))
            .max();
        assert!(d <= Some(1), "{d:?}");
        // A camera mounted at +off with the robot at yaw − off sees the same world.
        let off = TAU * 64.0 / w as f64;
        let mut p3 = Preprocessor::new(PanoramaConfig {
            column0_offset: off,
            ..PanoramaConfig::default()
        })
        .unwrap();
        let c = p3
            .process(
                PanoramaRef::new(&ccw, w, h, PixelFormat::Rgb8).unwrap(),
                yaw - off,
            )
            .unwrap();
        let d = a
            .pixels()
            .iter()
            .zip(c.pixels())
            .map(|(&x, &y)| x.abs_diff(y))
            .max();
        assert!(d <= Some(1), "{d:?}");
    }

    #[test]
    fn mono8_identity_size_and_upsampling() {
        let img = GrayImage::from_fn(16, 8, |x, y| (x * 16 + y) as u8).unwrap();
        let mut p = Preprocessor::new(PanoramaConfig {
            out_width: 16,
            out_height: 8,
            ..PanoramaConfig::default()
        })
        .unwrap();
        let out = p
            .process(
                PanoramaRef::new(img.pixels(), 16, 8, PixelFormat::Mono8).unwrap(),
                0.0,
            )
            .unwrap();
        assert_eq!(out, img);
        // Yaw of exactly 3 columns: world angle 0 is seen by input column −3 ≡ 13, so
        // output column u = input column u − 3, i.e. a roll by +3.
        let yaw = TAU * 3.0 / 16.0;
        let out = p
            .process(
                PanoramaRef::new(img.pixels(), 16, 8, PixelFormat::Mono8).unwrap(),
                yaw,
            )
            .unwrap();
        assert_eq!(out, img.rolled(3));
        // Upsampling 16×8 → 32×16: output column 4 is centred on input column 2, output
        // column 5 halfway between input columns 2 and 3; rows duplicate.
        let mut up = Preprocessor::new(PanoramaConfig {
            out_width: 32,
            out_height: 16,
            ..PanoramaConfig::default()
        })
        .unwrap();
        let out = up
            .process(
                PanoramaRef::new(img.pixels(), 16, 8, PixelFormat::Mono8).unwrap(),
                0.0,
            )
            .unwrap();
        assert_eq!(out.get(4, 7), img.get(2, 3));
        assert_eq!(out.get(4, 6), img.get(2, 3));
        assert_eq!(out.get(5, 7), Some((35 + 51) / 2));
    }
}

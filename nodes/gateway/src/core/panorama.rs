//! `sensor_msgs/Image` from one 360° camera or several cameras → the stack's panorama
//! (a [`PanoramaHeader`] and its tightly packed pixel bytes).
//!
//! Camera images run left to right = clockwise; the stack's panorama columns run
//! counter-clockwise, so every image is flipped horizontally. Several cameras are joined
//! side by side in the order of their mount yaw (counter-clockwise); they must be evenly
//! spaced around the robot, each covering `2π / N`, and share size and colour-ness.
//! `rgb8` and `bgr8` become [`PixelEncoding::Rgb8`], `mono8` stays [`PixelEncoding::Mono8`].
//!
//! Two steps, so the process can write straight into a shared-memory loan:
//! [`CameraRig::plan`] checks the images and returns the header and the byte count,
//! [`CameraRig::write`] fills a buffer of exactly that size.

use std::f64::consts::{PI, TAU};
use std::mem::MaybeUninit;

use aifnav_messages::{FieldName, PanoramaHeader, PixelEncoding, StampChain, wrap_angle};
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::sensor_msgs::Image;

/// An image encoding the gateway translates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RosEncoding {
    /// `rgb8`.
    Rgb8,
    /// `bgr8`.
    Bgr8,
    /// `mono8`.
    Mono8,
}

impl RosEncoding {
    /// Parses a `sensor_msgs/Image.encoding`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "rgb8" => Some(Self::Rgb8),
            "bgr8" => Some(Self::Bgr8),
            "mono8" => Some(Self::Mono8),
            _ => None,
        }
    }

    /// Bytes a pixel.
    pub const fn channels(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Mono8 => 1,
        }
    }

    /// The stack's encoding it becomes.
    pub const fn pixel_encoding(self) -> PixelEncoding {
        match self {
            Self::Rgb8 | Self::Bgr8 => PixelEncoding::Rgb8,
            Self::Mono8 => PixelEncoding::Mono8,
        }
    }
}

/// The cameras as the profile describes them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// Per camera (in the order the images are passed): the direction its image centre
    /// looks in, relative to the robot's forward axis, radians counter-clockwise.
    pub mount_yaws: Vec<f64>,
    /// The `width x height` every image must have; `None` accepts any (equal) size.
    #[serde(default)]
    pub image_size: Option<(u32, u32)>,
    /// The `header.frame_id` every image must have; `None` accepts any.
    #[serde(default)]
    pub frame_id: Option<String>,
}

impl RigConfig {
    /// One 360° camera whose image's rightmost column (the panorama's column 0 after the
    /// flip) looks at `column0_yaw` (the profile's `camera.mount_yaw`), `width` columns.
    pub fn panoramic(column0_yaw: f64, width: u32, height: u32) -> Self {
        Self {
            mount_yaws: vec![column0_yaw + PI - PI / f64::from(width.max(1))],
            image_size: Some((width, height)),
            frame_id: None,
        }
    }

    /// One 360° picture of any size and frame, its centre looking ahead (mount yaw 0): a
    /// goal picture, whose heading nobody relies on (perception tries every heading).
    pub fn any_picture() -> Self {
        Self {
            mount_yaws: vec![0.0],
            image_size: None,
            frame_id: None,
        }
    }
}

/// Why a camera rig configuration is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    /// No camera.
    #[error("camera rig: mount_yaws is empty")]
    NoCamera,
    /// A non-finite mount yaw.
    #[error("camera rig: mount_yaws[{index}] = {value}: must be finite")]
    NotFinite {
        /// Which camera.
        index: usize,
        /// Its yaw.
        value: f64,
    },
    /// Cameras not evenly spaced (each must cover `2π / N`).
    #[error(
        "camera rig: mount_yaws[{index}] = {value}: cameras must be evenly spaced {spacing} rad apart"
    )]
    Spacing {
        /// Which camera.
        index: usize,
        /// Its yaw.
        value: f64,
        /// The spacing required.
        spacing: f64,
    },
    /// A zero image size.
    #[error("camera rig: image_size = {width} x {height}: must be positive")]
    ImageSize {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
}

/// A checked camera rig: the cameras in panorama order.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRig {
    /// Indices into the images as passed, sorted by mount yaw.
    order: Vec<usize>,
    /// Yaw of the first camera in `order`.
    first_yaw: f64,
    image_size: Option<(u32, u32)>,
    frame_id: Option<String>,
}

/// What [`CameraRig::plan`] found: the header to publish and the payload size.
#[derive(Debug, Clone, PartialEq)]
pub struct PanoramaPlan {
    /// The header (validated).
    pub header: PanoramaHeader,
    /// Bytes of the pixel payload.
    pub len: usize,
    encodings: Vec<RosEncoding>,
}

const SPACING_TOLERANCE: f64 = 1e-3;

impl CameraRig {
    /// Checks the configuration.
    pub fn new(cfg: &RigConfig) -> Result<Self, RigError> {
        let n = cfg.mount_yaws.len();
        if n == 0 {
            return Err(RigError::NoCamera);
        }
        if let Some((width, height)) = cfg.image_size
            && (width == 0 || height == 0)
        {
            return Err(RigError::ImageSize { width, height });
        }
        for (index, &value) in cfg.mount_yaws.iter().enumerate() {
            if !value.is_finite() {
                return Err(RigError::NotFinite { index, value });
            }
        }
        let mut order: Vec<usize> = (0..n).collect();
        let key = |i: usize| wrap_angle(cfg.mount_yaws[i]);
        order.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
        let spacing = TAU / n as f64;
        let first_yaw = cfg.mount_yaws[order[0]];
        for (k, &i) in order.iter().enumerate() {
            let want = first_yaw + k as f64 * spacing;
            if wrap_angle(cfg.mount_yaws[i] - want).abs() > SPACING_TOLERANCE {
                return Err(RigError::Spacing {
                    index: i,
                    value: cfg.mount_yaws[i],
                    spacing,
                });
            }
        }
        Ok(Self {
            order,
            first_yaw,
            image_size: cfg.image_size,
            frame_id: cfg.frame_id.clone(),
        })
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.order.len()
    }

    /// Checks one camera's image on its own (frame, stamp, encoding, size, step and data
    /// length), as [`CameraRig::plan`] checks each: with a configured image size, that
    /// size; without, any non-zero size. Returns its encoding.
    pub fn check(&self, img: &Image) -> Result<RosEncoding, Rejection> {
        let size = self.image_size.unwrap_or((img.width, img.height));
        self.check_one(img, size).map(|(enc, _)| enc)
    }

    /// One image against the size `(width, height)`: its encoding and sensor stamp.
    fn check_one(
        &self,
        img: &Image,
        (ew, eh): (u32, u32),
    ) -> Result<(RosEncoding, u64), Rejection> {
        let f = FieldName::new;
        check::frame(
            f("Image.header.frame_id"),
            &img.header.frame_id,
            self.frame_id.as_deref(),
        )?;
        let stamp = check::stamp(f("Image.header.stamp"), img.header.stamp)?;
        let enc = RosEncoding::parse(&img.encoding).ok_or_else(|| Rejection::UnknownEncoding {
            field: f("Image.encoding"),
            value: img.encoding.clone(),
        })?;
        if img.width != ew || img.height != eh || img.width == 0 || img.height == 0 {
            return Err(Rejection::SizeMismatch {
                field: f("Image.width"),
                actual_width: img.width,
                actual_height: img.height,
                expected_width: ew.max(1),
                expected_height: eh.max(1),
            });
        }
        let row = img.width as usize * enc.channels();
        if (img.step as usize) < row {
            return Err(Rejection::ShortImageData {
                field: f("Image.step"),
                actual: img.step as usize,
                expected: row,
                height: 1,
                step: img.step,
            });
        }
        let needed = img.step as usize * img.height as usize;
        if img.data.len() < needed {
            return Err(Rejection::ShortImageData {
                field: f("Image.data"),
                actual: img.data.len(),
                expected: needed,
                height: img.height,
                step: img.step,
            });
        }
        Ok((enc, stamp))
    }

    /// Checks `images` (one per camera, in configuration order) taken while the robot's
    /// odometry yaw was `robot_yaw`; `now_ns` is the ingest stamp.
    pub fn plan(
        &self,
        images: &[&Image],
        robot_yaw: f64,
        now_ns: u64,
    ) -> Result<PanoramaPlan, Rejection> {
        let f = FieldName::new;
        if images.len() != self.order.len() {
            return Err(Rejection::Inconsistent {
                field: f("Image"),
                value: images.len() as f64,
                reason: format!("{} cameras are configured", self.order.len()),
            });
        }
        let robot_yaw = check::finite(f("Odom.yaw"), robot_yaw)?;
        let mut encodings = Vec::with_capacity(images.len());
        let mut sensor_ns = u64::MAX;
        let (w0, h0) = (images[0].width, images[0].height);
        for img in images {
            let (enc, stamp) = self.check_one(img, self.image_size.unwrap_or((w0, h0)))?;
            sensor_ns = sensor_ns.min(stamp);
            if let Some(first) = encodings.first()
                && RosEncoding::pixel_encoding(*first) != enc.pixel_encoding()
            {
                return Err(Rejection::Inconsistent {
                    field: f("Image.encoding"),
                    value: encodings.len() as f64,
                    reason: format!(
                        "camera {} is {:?}, camera 0 is {:?}: colour and mono cannot be joined",
                        encodings.len(),
                        img.encoding,
                        images[0].encoding
                    ),
                });
            }
            encodings.push(enc);
        }
        let n = images.len() as u64;
        let width = u64::from(w0) * n;
        if width > u64::from(PanoramaHeader::MAX_WIDTH) {
            return Err(Rejection::OverCapacity {
                field: f("Image.width"),
                value: width as usize,
                capacity: PanoramaHeader::MAX_WIDTH as usize,
            });
        }
        let width = width as u32;
        let heading =
            wrap_angle(robot_yaw + self.first_yaw - PI / n as f64 + PI / f64::from(width));
        let stamps = StampChain {
            sensor_ns,
            ingest_ns: now_ns,
            ..StampChain::default()
        };
        let header =
            PanoramaHeader::new(stamps, heading, width, h0, encodings[0].pixel_encoding())?;
        let len = header.payload_len().unwrap_or(0);
        Ok(PanoramaPlan {
            header,
            len,
            encodings,
        })
    }

    /// Writes the panorama `plan` describes into `out` (exactly `plan.len` bytes), from the
    /// same `images` that were planned: every byte once, straight into `out` (a loan in
    /// shared memory, or a buffer), row by row, without an intermediate buffer.
    pub fn write<O: PixelSink + ?Sized>(
        &self,
        plan: &PanoramaPlan,
        images: &[&Image],
        out: &mut O,
    ) -> Result<(), Rejection> {
        if out.len() != plan.len || images.len() != self.order.len() {
            return Err(Rejection::Inconsistent {
                field: FieldName::new("PanoramaHeader.payload"),
                value: out.len() as f64,
                reason: format!(
                    "the plan needs {} bytes from {} images",
                    plan.len,
                    self.order.len()
                ),
            });
        }
        match out.pixels_mut() {
            PixelsMut::Init(o) => self.write_rows(plan, images, o),
            PixelsMut::Uninit(o) => self.write_rows(plan, images, o),
        }
    }

    fn write_rows<E: Byte>(
        &self,
        plan: &PanoramaPlan,
        images: &[&Image],
        out: &mut [E],
    ) -> Result<(), Rejection> {
        let out_ch = plan.header.encoding().map_or(1, |e| e.channels() as usize);
        let w = plan.header.width as usize / self.order.len();
        let cam_row = w * out_ch;
        let out_row = plan.header.width as usize * out_ch;
        for (slot, &cam) in self.order.iter().enumerate() {
            let img = images[cam];
            let enc = plan.encodings[cam];
            let step = img.step as usize;
            for r in 0..plan.header.height as usize {
                let src = img.data.get(r * step..r * step + w * enc.channels());
                let at = r * out_row + slot * cam_row;
                let (Some(src), Some(dst)) = (src, out.get_mut(at..at + cam_row)) else {
                    return Err(Rejection::ShortImageData {
                        field: FieldName::new("Image.data"),
                        actual: img.data.len(),
                        expected: step * img.height as usize,
                        height: img.height,
                        step: img.step,
                    });
                };
                flip_row(src, dst, enc);
            }
        }
        Ok(())
    }

    /// [`CameraRig::plan`] and [`CameraRig::write`] into a new buffer.
    pub fn join(
        &self,
        images: &[&Image],
        robot_yaw: f64,
        now_ns: u64,
    ) -> Result<(PanoramaHeader, Vec<u8>), Rejection> {
        let plan = self.plan(images, robot_yaw, now_ns)?;
        let mut out = vec![0; plan.len];
        self.write(&plan, images, &mut out)?;
        Ok((plan.header, out))
    }
}

/// Where a panorama's pixels are written ([`CameraRig::write`]): a buffer of bytes, or
/// one not initialised yet (a sample loaned in shared memory, see the transport's
/// `PanoramaPub::send_with`), which the writer initialises, every byte once.
pub trait PixelSink {
    /// Bytes.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The bytes, to be written in place.
    fn pixels_mut(&mut self) -> PixelsMut<'_>;
}

/// The bytes of a [`PixelSink`].
pub enum PixelsMut<'a> {
    /// Initialised bytes (a buffer).
    Init(&'a mut [u8]),
    /// Bytes not initialised yet (a loan).
    Uninit(&'a mut [MaybeUninit<u8>]),
}

impl PixelSink for [u8] {
    fn len(&self) -> usize {
        <[u8]>::len(self)
    }
    fn pixels_mut(&mut self) -> PixelsMut<'_> {
        PixelsMut::Init(self)
    }
}

impl PixelSink for Vec<u8> {
    fn len(&self) -> usize {
        Vec::len(self)
    }
    fn pixels_mut(&mut self) -> PixelsMut<'_> {
        PixelsMut::Init(self)
    }
}

impl PixelSink for [MaybeUninit<u8>] {
    fn len(&self) -> usize {
        <[MaybeUninit<u8>]>::len(self)
    }
    fn pixels_mut(&mut self) -> PixelsMut<'_> {
        PixelsMut::Uninit(self)
    }
}

/// An output byte, initialised or not: the flip is monomorphised for each.
trait Byte: Sized {
    /// `dst = src` (as long).
    fn copy(dst: &mut [Self], src: &[u8]);
    fn set(&mut self, v: u8);
}

impl Byte for u8 {
    #[inline(always)]
    fn copy(dst: &mut [u8], src: &[u8]) {
        dst.copy_from_slice(src);
    }
    #[inline(always)]
    fn set(&mut self, v: u8) {
        *self = v;
    }
}

impl Byte for MaybeUninit<u8> {
    #[inline(always)]
    fn copy(dst: &mut [Self], src: &[u8]) {
        dst.write_copy_of_slice(src);
    }
    #[inline(always)]
    fn set(&mut self, v: u8) {
        self.write(v);
    }
}

/// Bytes a block of the `rgb8` flip: 4 pixels, in a register pair.
const RGB_BLOCK: usize = 12;
/// Bytes a block of the byte-reversing flip (`mono8`, `bgr8`).
const MONO_BLOCK: usize = 16;

/// One row reversed left to right, BGR turned into RGB, written into `dst` (as long as
/// `src`) in one pass: whole blocks of pixels from the end of `src` to the start of `dst`
/// (each block reversed in registers and stored at once), then the bytes left over (the
/// first ones of `src`, the last ones of `dst`) one by one. A `bgr8` row reversed byte by
/// byte is the `rgb8` row reversed pixel by pixel (each pixel's bytes turn around too),
/// so `bgr8` goes the way of `mono8`.
fn flip_row<E: Byte>(src: &[u8], dst: &mut [E], enc: RosEncoding) {
    debug_assert_eq!(src.len(), dst.len());
    match enc {
        RosEncoding::Mono8 | RosEncoding::Bgr8 => {
            let mut out = dst.chunks_exact_mut(MONO_BLOCK);
            for (d, s) in out.by_ref().zip(src.rchunks_exact(MONO_BLOCK)) {
                let mut block = [0u8; MONO_BLOCK];
                block.copy_from_slice(s);
                E::copy(d, &u128::from_le_bytes(block).to_be_bytes());
            }
            let rest = out.into_remainder();
            let n = rest.len();
            for (d, &v) in rest.iter_mut().zip(src[..n].iter().rev()) {
                d.set(v);
            }
        }
        RosEncoding::Rgb8 => {
            const PIXEL: u128 = 0xFF_FFFF;
            let mut out = dst.chunks_exact_mut(RGB_BLOCK);
            for (d, s) in out.by_ref().zip(src.rchunks_exact(RGB_BLOCK)) {
                let mut block = [0u8; 16];
                block[..RGB_BLOCK].copy_from_slice(s);
                // Pixels a, b, c, d (24 bits each, a lowest) become d, c, b, a.
                let v = u128::from_le_bytes(block);
                let o = ((v >> 72) & PIXEL)
                    | (((v >> 48) & PIXEL) << 24)
                    | (((v >> 24) & PIXEL) << 48)
                    | ((v & PIXEL) << 72);
                E::copy(d, &o.to_le_bytes()[..RGB_BLOCK]);
            }
            let rest = out.into_remainder();
            let n = rest.len();
            for (o, i) in rest.chunks_exact_mut(3).zip(src[..n].chunks_exact(3).rev()) {
                E::copy(o, i);
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::core::RejectKind;
    use crate::ros::msg::builtin_interfaces::Time;
    use crate::ros::msg::std_msgs::Header;

    /// A `w x h` image whose pixel `(row, col)` has bytes `[row, col, k]` (colour) or
    /// `row * 16 + col` (mono), with `pad` extra bytes a row.
    pub(crate) fn image(w: u32, h: u32, enc: &str, k: u8, pad: u32) -> Image {
        let ch = RosEncoding::parse(enc).map_or(3, RosEncoding::channels) as u32;
        let step = w * ch + pad;
        let mut data = vec![0xEE; (step * h) as usize];
        for r in 0..h {
            for c in 0..w {
                let at = (r * step + c * ch) as usize;
                if ch == 1 {
                    data[at] = (r * 16 + c) as u8;
                } else {
                    data[at..at + 3].copy_from_slice(&[r as u8, c as u8, k]);
                }
            }
        }
        Image {
            header: Header {
                stamp: Time {
                    sec: 1,
                    nanosec: u32::from(k),
                },
                frame_id: "camera".into(),
            },
            height: h,
            width: w,
            encoding: enc.into(),
            is_bigendian: 0,
            step,
            data,
        }
    }

    #[test]
    fn one_camera_is_flipped() {
        let rig = CameraRig::new(&RigConfig::any_picture()).unwrap();
        let img = image(4, 2, "rgb8", 9, 2);
        let (h, px) = rig.join(&[&img], 0.0, 5).unwrap();
        assert_eq!((h.width, h.height), (4, 2));
        assert_eq!(h.encoding().unwrap(), PixelEncoding::Rgb8);
        h.validate_payload(px.len()).unwrap();
        // Row 1, output column 0 is raw column 3.
        assert_eq!(&px[12..15], &[1, 3, 9]);
        assert_eq!(&px[21..24], &[1, 0, 9]);
        // Column 0 looks just right of straight behind (the rightmost raw column).
        let c0 = h.column_direction(0.0);
        assert!((wrap_angle(c0 - (-PI + PI / 4.0))).abs() < 1e-12, "{c0}");
        assert_eq!(h.stamps.sensor_ns, 1_000_000_009);
    }

    /// The flip written the plain way: pixel by pixel, BGR swapped, cameras side by side.
    fn reference(rig: &CameraRig, images: &[&Image]) -> Vec<u8> {
        let mut out = Vec::new();
        let h = images[0].height as usize;
        for r in 0..h {
            for &cam in &rig.order {
                let img = images[cam];
                let enc = RosEncoding::parse(&img.encoding).unwrap();
                let ch = enc.channels();
                let row = &img.data[r * img.step as usize..];
                for c in (0..img.width as usize).rev() {
                    let px = &row[c * ch..c * ch + ch];
                    match enc {
                        RosEncoding::Bgr8 => out.extend([px[2], px[1], px[0]]),
                        _ => out.extend_from_slice(px),
                    }
                }
            }
        }
        out
    }

    #[test]
    fn the_one_pass_flip_is_the_plain_flip_into_either_sink() {
        for enc in ["rgb8", "bgr8", "mono8"] {
            for cameras in [1usize, 2, 4] {
                for w in 1..=7u32 {
                    for pad in [0u32, 1, 3] {
                        let yaws = (0..cameras)
                            .map(|k| 0.2 + k as f64 * TAU / cameras as f64)
                            .collect();
                        let rig = CameraRig::new(&RigConfig {
                            mount_yaws: yaws,
                            image_size: None,
                            frame_id: None,
                        })
                        .unwrap();
                        let imgs: Vec<Image> = (0..cameras)
                            .map(|k| image(w, 3, enc, k as u8, pad))
                            .collect();
                        let refs: Vec<&Image> = imgs.iter().collect();
                        let want = reference(&rig, &refs);
                        let (_, got) = rig.join(&refs, 0.0, 5).unwrap();
                        assert_eq!(got, want, "{enc}, {cameras} cameras, width {w}, pad {pad}");
                        let plan = rig.plan(&refs, 0.0, 5).unwrap();
                        let mut loan = vec![MaybeUninit::<u8>::uninit(); plan.len];
                        rig.write(&plan, &refs, &mut loan[..]).unwrap();
                        // SAFETY: `write` returned Ok, so it wrote every byte of the plan.
                        let loan: Vec<u8> =
                            loan.iter().map(|b| unsafe { b.assume_init() }).collect();
                        assert_eq!(loan, want, "{enc} into a loan");
                    }
                }
            }
        }
    }

    #[test]
    fn panoramic_profile_yaw_is_the_heading_offset() {
        let rig = CameraRig::new(&RigConfig::panoramic(0.3, 8, 2)).unwrap();
        let img = image(8, 2, "mono8", 0, 0);
        let (h, px) = rig.join(&[&img], 1.0, 5).unwrap();
        assert!((wrap_angle(h.heading - 1.3)).abs() < 1e-12, "{}", h.heading);
        assert_eq!(px[0], 7);
        assert_eq!(px[8 + 7], 16);
    }

    #[test]
    fn cameras_are_joined_by_mount_yaw() {
        // Given out of order: back (π), left (π/2), front (0), right (-π/2).
        let yaws = vec![PI, PI / 2.0, 0.0, -PI / 2.0];
        let rig = CameraRig::new(&RigConfig {
            mount_yaws: yaws,
            image_size: Some((2, 1)),
            frame_id: Some("camera".into()),
        })
        .unwrap();
        let imgs: Vec<Image> = (0..4).map(|k| image(2, 1, "bgr8", k, 0)).collect();
        let refs: Vec<&Image> = imgs.iter().collect();
        let (h, px) = rig.join(&refs, 0.0, 5).unwrap();
        assert_eq!(h.width, 8);
        // Sorted by wrapped yaw: right (-π/2, image 3), front (image 2), left (image 1),
        // back (image 0). BGR [r, c, k] becomes RGB [k, c, r]; each image flipped.
        let cams: Vec<u8> = px.chunks(3).map(|p| p[0]).collect();
        assert_eq!(cams, vec![3, 3, 2, 2, 1, 1, 0, 0]);
        assert_eq!(&px[0..6], &[3, 1, 0, 3, 0, 0]);
        // The centre of the front camera (between columns 2 and 3) looks straight ahead.
        assert!(h.column_direction(2.5).abs() < 1e-12);
        assert_eq!(h.stamps.sensor_ns, 1_000_000_000);
    }

    #[test]
    fn rig_config_errors() {
        let cfg = |y: Vec<f64>| RigConfig {
            mount_yaws: y,
            image_size: None,
            frame_id: None,
        };
        assert_eq!(CameraRig::new(&cfg(vec![])), Err(RigError::NoCamera));
        assert!(matches!(
            CameraRig::new(&cfg(vec![0.0, 1.0])),
            Err(RigError::Spacing { .. })
        ));
        assert!(matches!(
            CameraRig::new(&cfg(vec![f64::NAN])),
            Err(RigError::NotFinite { index: 0, .. })
        ));
        CameraRig::new(&cfg(vec![0.1, 0.1 + PI])).unwrap();
    }

    #[test]
    fn malformed_images() {
        let rig = CameraRig::new(&RigConfig {
            mount_yaws: vec![0.0],
            image_size: Some((4, 2)),
            frame_id: None,
        })
        .unwrap();
        let check = |img: &Image, kind: RejectKind, text: &str| {
            let e = rig.join(&[img], 0.0, 1).unwrap_err();
            assert_eq!(e.kind(), kind, "{e}");
            assert!(e.to_string().contains(text), "{e} lacks {text}");
        };
        let mut img = image(4, 2, "rgb8", 0, 0);
        img.data.truncate(23);
        check(&img, RejectKind::ShortImageData, "Image.data = 23 bytes");
        let img = image(4, 2, "yuv422", 0, 0);
        check(&img, RejectKind::UnknownEncoding, "\"yuv422\"");
        let img = image(5, 2, "rgb8", 0, 0);
        check(&img, RejectKind::SizeMismatch, "5 x 2: expected 4 x 2");
        let mut img = image(4, 2, "rgb8", 0, 0);
        img.step = 11;
        check(&img, RejectKind::ShortImageData, "Image.step");
        let mut img = image(4, 2, "rgb8", 0, 0);
        img.header.stamp.sec = -1;
        check(&img, RejectKind::BadStamp, "Image.header.stamp");
        let img = image(4, 2, "rgb8", 0, 0);
        let e = rig.join(&[&img, &img], 0.0, 1).unwrap_err();
        assert_eq!(e.kind(), RejectKind::Inconsistent);
    }

    #[test]
    fn colour_and_mono_do_not_mix() {
        let rig = CameraRig::new(&RigConfig {
            mount_yaws: vec![0.0, PI],
            image_size: None,
            frame_id: None,
        })
        .unwrap();
        let (a, b) = (image(2, 2, "rgb8", 0, 0), image(2, 2, "mono8", 0, 0));
        let e = rig.join(&[&a, &b], 0.0, 1).unwrap_err();
        assert!(e.to_string().contains("colour and mono"), "{e}");
        let c = image(2, 2, "bgr8", 0, 0);
        rig.join(&[&a, &c], 0.0, 1).unwrap();
    }
}

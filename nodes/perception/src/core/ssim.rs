//! Grayscale SSIM, identical to scikit-image's `skimage.metrics.structural_similarity`
//! with its defaults, plus the circular column-shift search used for panoramas.
//!
//! # What is computed
//!
//! scikit-image (0.26, `gaussian_weights=False`, `use_sample_covariance=True`) computes,
//! for every pixel, 7×7 box means `ux, uy, uxx, uyy, uxy` with
//! `scipy.ndimage.uniform_filter(size=7)` (boundary mode `reflect`), then
//! `vx = cov_norm·(uxx − ux²)`, `vy`, `vxy` likewise with `cov_norm = N/(N−1)`, N = 49,
//! `C1 = (K1·R)²`, `C2 = (K2·R)²` (K1 = 0.01, K2 = 0.03, R = `data_range`) and
//!
//! ```text
//! S = (2·ux·uy + C1)(2·vxy + C2) / ((ux² + uy² + C1)(vx + vy + C2))
//! ```
//!
//! and returns the mean of `S` over the image cropped by `(7 − 1)/2 = 3` pixels on every
//! side. The pixels that survive the crop are exactly those whose 7×7 window lies inside
//! the image, so the `reflect` boundary never reaches the result: SSIM here is the mean
//! over the `(W − 6)·(H − 6)` windows fully inside the image. Images smaller than 7×7
//! are rejected ([`PerceptionError::TooSmall`]), as scikit-image does.
//!
//! # Units and `data_range`
//!
//! The fast kernel works on [`GrayImage`] (8-bit) with [`SsimParams::U8`]
//! (`data_range = 255`, the default): this is `structural_similarity(a, b,
//! data_range=255)` on `uint8` arrays, and equals `structural_similarity(a/255, b/255,
//! data_range=1.0)` on float images in [0, 1] (SSIM does not change when the data and
//! `data_range` are scaled together). [`ssim_f64`] takes float images and an explicit
//! `data_range` (use [`SsimParams::UNIT_FLOAT`] for images in [0, 1]).
//!
//! # How it is computed
//!
//! 8-bit pixels make every window sum an exact integer: Σx ≤ 49·255, Σx² ≤ 49·255², and
//! the cancellation-prone terms `N·Σx² − (Σx)²` and `N·Σxy − Σx·Σy` (scaled variances) are
//! formed exactly (integers below 3.2·10⁸, exact in f64). Only the final ratio rounds
//! (f64), so the result matches scikit-image to ~1e-13. Window sums come from
//! separable running sums (vertical running sums per column, horizontal 7-tap sums), the
//! product Σxy is recomputed per shift; nothing allocates once the buffers have grown to
//! the image size.
//!
//! # Circular shifts
//!
//! `best_shift` maximises `SSIM(a, roll(b, s))` over `s ∈ −m..=m`, where `roll` is
//! `numpy.roll(b, s, axis=1)` ([`GrayImage::rolled`]): the rolled image is an ordinary
//! image (its windows do not wrap around the border of the *rolled* image), exactly as
//! scikit-image would see it. b's window statistics are computed once per call for all
//! circular positions; a's once per [`PreparedView`].

use crate::core::error::{PerceptionError, Result};
use crate::core::gray::GrayImage;

/// Side of the (uniform) SSIM window.
pub const WIN: usize = 7;
/// Pixels per window, N.
const NP: i32 = (WIN * WIN) as i32;
const NPF: f64 = NP as f64;
/// Windows are evaluated only where they fit: the result skips `WIN - 1` columns/rows.
const EDGE: usize = WIN - 1;

/// SSIM constants. The window (7×7 uniform) and the sample covariance are fixed; they
/// are scikit-image's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsimParams {
    /// K1 (0.01).
    pub k1: f64,
    /// K2 (0.03).
    pub k2: f64,
    /// Dynamic range of the pixel values: 255 for 8-bit images, 1.0 for floats in [0, 1].
    pub data_range: f64,
}

impl SsimParams {
    /// 8-bit images: K1 0.01, K2 0.03, `data_range` 255.
    pub const U8: SsimParams = SsimParams {
        k1: 0.01,
        k2: 0.03,
        data_range: 255.0,
    };
    /// Float images in [0, 1]: K1 0.01, K2 0.03, `data_range` 1.0.
    pub const UNIT_FLOAT: SsimParams = SsimParams {
        k1: 0.01,
        k2: 0.03,
        data_range: 1.0,
    };

    fn validate(&self) -> Result<()> {
        for (field, v) in [("k1", self.k1), ("k2", self.k2)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PerceptionError::param(field, v, "must be finite and >= 0"));
            }
        }
        if !(self.data_range.is_finite() && self.data_range > 0.0) {
            return Err(PerceptionError::param(
                "data_range",
                self.data_range,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    fn c1(&self) -> f64 {
        (self.k1 * self.data_range).powi(2)
    }
    fn c2(&self) -> f64 {
        (self.k2 * self.data_range).powi(2)
    }
}

impl Default for SsimParams {
    /// [`SsimParams::U8`].
    fn default() -> Self {
        SsimParams::U8
    }
}

/// Result of a shift search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftMatch {
    /// `SSIM(a, roll(b, shift))`.
    pub score: f64,
    /// Columns, `numpy.roll` sign convention: `+s` moves b's content towards higher
    /// column indices. With `b = a.rolled(k)` the best shift is `−k`.
    pub shift: i32,
}

/// Counters of the work done by a [`SsimScratch`] since it was created (or reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct KernelStats {
    /// Shifts evaluated to the end.
    pub shifts_full: u64,
    /// Shifts abandoned early because they could no longer reach the floor.
    pub shifts_pruned: u64,
    /// SSIM windows evaluated.
    pub windows: u64,
}

fn check_sizes(aw: usize, ah: usize, bw: usize, bh: usize) -> Result<()> {
    if (aw, ah) != (bw, bh) {
        return Err(PerceptionError::SizeMismatch {
            a_width: aw,
            a_height: ah,
            b_width: bw,
            b_height: bh,
        });
    }
    check_window(aw, ah)
}

fn check_window(w: usize, h: usize) -> Result<()> {
    if w < WIN || h < WIN {
        return Err(PerceptionError::TooSmall {
            width: w,
            height: h,
            window: WIN,
        });
    }
    Ok(())
}

/// Shifts 0, −1, +1, −2, +2, … up to `max_shift` clamped to `w/2`, each distinct roll
/// once (with an even width, +w/2 is the same image as −w/2).
fn shift_order(max_shift: usize, w: usize) -> impl Iterator<Item = i32> {
    let m = max_shift.min(w / 2) as i32;
    std::iter::once(0).chain((1..=m).flat_map(move |k| {
        let plus = (2 * k as usize != w).then_some(k);
        std::iter::once(-k).chain(plus)
    }))
}

/// `out[p] = Σ_{k<7} v[p + k]` for `p < out.len()`; `v.len() >= out.len() + 6`.
/// Seven shifted views of `v`, all of length `n`, so the loop has no bounds checks and
/// vectorises (7 loads, 6 adds, 1 store per lane group).
#[inline(always)]
fn hsum7(v: &[i32], out: &mut [i32]) {
    let n = out.len();
    let (v0, v1, v2, v3) = (&v[..n], &v[1..n + 1], &v[2..n + 2], &v[3..n + 3]);
    let (v4, v5, v6) = (&v[4..n + 4], &v[5..n + 5], &v[6..n + 6]);
    for i in 0..n {
        out[i] = v0[i] + v1[i] + v2[i] + v3[i] + v4[i] + v5[i] + v6[i];
    }
}

/// Vertical running sums of `x` and `x²` over 7 rows, for window row `i`: `img` is
/// row-major with row stride `stride`, the first `vs.len()` columns of each row are summed.
#[inline(always)]
fn vertical_step(img: &[u8], stride: usize, i: usize, vs: &mut [i32], vss: &mut [i32]) {
    let w = vs.len();
    if i == 0 {
        vs.fill(0);
        vss.fill(0);
        for r in 0..WIN {
            let row = &img[r * stride..][..w];
            for ((s, ss), &x) in vs.iter_mut().zip(vss.iter_mut()).zip(row) {
                let x = i32::from(x);
                *s += x;
                *ss += x * x;
            }
        }
    } else {
        let old = &img[(i - 1) * stride..][..w];
        let new = &img[(i + EDGE) * stride..][..w];
        for (((s, ss), &o), &n) in vs.iter_mut().zip(vss.iter_mut()).zip(old).zip(new) {
            let (o, n) = (i32::from(o), i32::from(n));
            *s += n - o;
            *ss += n * n - o * o;
        }
    }
}

/// Window statistics of one image, one window row at a time: for window row `i` and
/// position `p < len`, `s = Σx` and `q = N·Σx² − (Σx)²` (= N(N−1)·sample variance) of
/// the 7×7 window whose top-left pixel is `(p, i)`. Rows must be computed in order
/// (0, 1, 2, …): the vertical running sums carry over.
#[derive(Clone, Default)]
struct WindowStats {
    /// Positions per window row.
    len: usize,
    /// Window rows computed so far.
    rows: usize,
    s: Vec<f64>,
    q: Vec<f64>,
    vs: Vec<i32>,
    vss: Vec<i32>,
    hs: Vec<i32>,
    hss: Vec<i32>,
}

impl WindowStats {
    /// Lays out for `hv` window rows of `len` positions, summing `len + 6` columns.
    fn reset(&mut self, hv: usize, len: usize) {
        self.len = len;
        self.rows = 0;
        self.s.resize(hv * len, 0.0);
        self.q.resize(hv * len, 0.0);
        self.vs.resize(len + EDGE, 0);
        self.vss.resize(len + EDGE, 0);
        self.hs.resize(len, 0);
        self.hss.resize(len, 0);
    }

    /// Computes the next window row of `img` (row stride `stride`, at least `len + 6`
    /// columns readable per row).
    #[inline(always)]
    fn next_row(&mut self, img: &[u8], stride: usize) {
        let (i, len) = (self.rows, self.len);
        vertical_step(img, stride, i, &mut self.vs, &mut self.vss);
        hsum7(&self.vs, &mut self.hs);
        hsum7(&self.vss, &mut self.hss);
        let srow = &mut self.s[i * len..(i + 1) * len];
        let qrow = &mut self.q[i * len..(i + 1) * len];
        for (((so, qo), &a), &aa) in srow
            .iter_mut()
            .zip(qrow.iter_mut())
            .zip(&self.hs)
            .zip(&self.hss)
        {
            // Exact: integers below 2^53.
            let (a, aa) = (f64::from(a), f64::from(aa));
            *so = a;
            *qo = NPF * aa - a * a;
        }
        self.rows += 1;
    }

    fn s_row(&self, i: usize) -> &[f64] {
        &self.s[i * self.len..(i + 1) * self.len]
    }
    fn q_row(&self, i: usize) -> &[f64] {
        &self.q[i * self.len..(i + 1) * self.len]
    }
}

/// One SSIM term per window, scaled so that every integer part is exact:
/// `S = (2t + C1·N²)(2(N·Σxy − t) + C2·N(N−1)) / ((Σx² + Σy² + C1·N²)(qx + qy + C2·N(N−1)))`
/// with `t = Σx·Σy` (Σ = window sums, q as in [`WindowStats`]).
#[inline(always)]
fn term(sx: f64, qx: f64, sy: f64, qy: f64, sxy: i32, c1n: f64, c2n: f64) -> f64 {
    // Every product and sum of integers here is an integer below 2^53, hence exact in
    // f64 (f64 rather than i32 because SSE2, the x86-64 baseline, has no vector i32
    // multiply but does have f64 ones).
    let t = sx * sy;
    let a1 = 2.0 * t + c1n;
    let b1 = sx * sx + sy * sy + c1n;
    let a2 = 2.0 * (NPF * f64::from(sxy) - t) + c2n;
    let b2 = qx + qy + c2n;
    (a1 * a2) / (b1 * b2)
}

/// Σ of [`term`] over a row of windows. Two passes so that both vectorise: the terms
/// into `buf` (a plain map over equal-length slices), then a sum with eight independent
/// accumulators (an in-order f64 sum would not vectorise).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn row_sum(
    sx: &[f64],
    qx: &[f64],
    sy: &[f64],
    qy: &[f64],
    sxy: &[i32],
    buf: &mut [f64],
    c1n: f64,
    c2n: f64,
) -> f64 {
    let n = buf.len();
    let (sx, qx, sy, qy, sxy) = (&sx[..n], &qx[..n], &sy[..n], &qy[..n], &sxy[..n]);
    for i in 0..n {
        buf[i] = term(sx[i], qx[i], sy[i], qy[i], sxy[i], c1n, c2n);
    }
    let mut acc = [0.0f64; 8];
    let mut chunks = buf.chunks_exact(8);
    for c in &mut chunks {
        for l in 0..8 {
            acc[l] += c[l];
        }
    }
    let tail: f64 = chunks.remainder().iter().sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// The statistics of the fixed image of a comparison (the one that is *not* shifted),
/// computed once and reused for every shift and every image it is compared with.
#[derive(Clone, Default)]
pub struct PreparedView {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
    /// Statistics of the windows inside the image (row length `width − 6`).
    stats: WindowStats,
    /// Global mean and standard deviation of the pixels (0‥255).
    mean: f64,
    std: f64,
}

impl std::fmt::Debug for PreparedView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedView")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl PreparedView {
    /// Prepares `img` (at least 7×7).
    pub fn new(img: &GrayImage) -> Result<Self> {
        let mut v = PreparedView::default();
        v.prepare(img)?;
        Ok(v)
    }

    /// Re-prepares in place for `img`, reusing the buffers (no allocation when the size
    /// does not grow).
    pub fn prepare(&mut self, img: &GrayImage) -> Result<()> {
        check_window(img.width(), img.height())?;
        let (w, h) = (img.width(), img.height());
        self.width = w;
        self.height = h;
        self.pixels.clear();
        self.pixels.extend_from_slice(img.pixels());
        self.stats.reset(h - EDGE, w - EDGE);
        for _ in 0..h - EDGE {
            self.stats.next_row(img.pixels(), w);
        }
        (self.mean, self.std) = img.mean_std();
        Ok(())
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// The prepared image's pixels.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }
    /// Global mean and standard deviation of the pixels (0‥255).
    pub fn mean_std(&self) -> (f64, f64) {
        (self.mean, self.std)
    }
}

/// The instruction set the kernel's loops are compiled for. Both give the same result
/// bit for bit: the same IEEE operations in the same order (no fused multiply-add), only
/// more lanes per instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    /// The x86-64 baseline (SSE2), or whatever the build targets elsewhere.
    Portable,
    /// AVX2 (x86-64 only, detected at run time): four f64 lanes, eight i32 lanes.
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Kernel {
    /// The widest kernel this CPU runs.
    fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2;
        }
        Kernel::Portable
    }
}

/// Reusable buffers (and constants) for the SSIM kernel: create one per thread and keep
/// it; after the first call at a given size nothing allocates.
#[derive(Clone)]
pub struct SsimScratch {
    params: SsimParams,
    /// Chosen once, when the scratch is made.
    kernel: Kernel,
    c1n: f64,
    c2n: f64,
    /// Image size the b-side buffers are laid out for.
    w: usize,
    h: usize,
    /// b, each row duplicated (row length 2w), so any rolled row is a contiguous slice.
    bext: Vec<u8>,
    /// b's circular window statistics (over `bext`, row length `2w − 6`), computed
    /// lazily row by row: a pruned comparison never needs the bottom rows.
    bstats: WindowStats,
    /// Vertical running Σxy per column, and its horizontal 7-sums.
    vxy: Vec<i32>,
    hxy: Vec<i32>,
    /// Per-window SSIM terms of one row.
    terms: Vec<f64>,
    /// A prepared copy of `a` for the convenience entry points taking two images.
    a_tmp: PreparedView,
    stats: KernelStats,
}

impl SsimScratch {
    /// Scratch for the given constants ([`SsimParams::U8`] for 8-bit images).
    pub fn new(params: SsimParams) -> Result<Self> {
        params.validate()?;
        let n = f64::from(NP);
        Ok(Self {
            params,
            kernel: Kernel::detect(),
            c1n: params.c1() * n * n,
            c2n: params.c2() * n * (n - 1.0),
            w: 0,
            h: 0,
            bext: Vec::new(),
            bstats: WindowStats::default(),
            vxy: Vec::new(),
            hxy: Vec::new(),
            terms: Vec::new(),
            a_tmp: PreparedView::default(),
            stats: KernelStats::default(),
        })
    }

    pub fn params(&self) -> SsimParams {
        self.params
    }

    /// Work counters (cumulative).
    pub fn stats(&self) -> KernelStats {
        self.stats
    }
    pub fn reset_stats(&mut self) {
        self.stats = KernelStats::default();
    }

    /// `SSIM(a, b)` = scikit-image's `structural_similarity(a, b, data_range=R)`.
    pub fn ssim(&mut self, a: &PreparedView, b: &GrayImage) -> Result<f64> {
        check_sizes(a.width, a.height, b.width(), b.height())?;
        self.prepare_b(b);
        Ok(self
            .eval_shift(a, 0, f64::NEG_INFINITY)
            .expect("no floor, never pruned"))
    }

    /// `SSIM(a, b)` for two plain images (prepares `a` into an internal buffer).
    pub fn ssim_images(&mut self, a: &GrayImage, b: &GrayImage) -> Result<f64> {
        let mut av = std::mem::take(&mut self.a_tmp);
        let r = av.prepare(a).and_then(|()| self.ssim(&av, b));
        self.a_tmp = av;
        r
    }

    /// The best `SSIM(a, roll(b, s))` over `s ∈ −max_shift..=max_shift` (see
    /// [`ShiftMatch`] for the sign). `max_shift` is clamped to `width/2` (larger shifts
    /// repeat smaller ones). Shifts are tried in the order 0, −1, +1, −2, +2, …; a tie
    /// keeps the earlier one (smaller |s|, then the negative one). A shift is abandoned
    /// once it provably cannot beat the best so far (exact: same result as evaluating
    /// all; see [`Self::shift_profile`] for every score).
    pub fn best_shift(
        &mut self,
        a: &PreparedView,
        b: &GrayImage,
        max_shift: usize,
    ) -> Result<ShiftMatch> {
        Ok(self
            .best_shift_at_least(a, b, max_shift, f64::NEG_INFINITY)?
            .expect("no floor, never pruned"))
    }

    /// [`Self::best_shift`] for two plain images.
    pub fn best_shift_images(
        &mut self,
        a: &GrayImage,
        b: &GrayImage,
        max_shift: usize,
    ) -> Result<ShiftMatch> {
        let mut av = std::mem::take(&mut self.a_tmp);
        let r = av
            .prepare(a)
            .and_then(|()| self.best_shift(&av, b, max_shift));
        self.a_tmp = av;
        r
    }

    /// [`Self::best_shift`] with exact early termination: returns `Some(best)` when the
    /// best score is `>= floor` (and then it is exactly the value `best_shift` returns),
    /// `None` when every shift scores below `floor`. A shift is abandoned as soon as
    /// its partial sum plus 1 for each remaining window (SSIM ≤ 1 per window) falls below
    /// `max(floor, best so far)`, so dissimilar images cost a fraction of a full search.
    pub fn best_shift_at_least(
        &mut self,
        a: &PreparedView,
        b: &GrayImage,
        max_shift: usize,
        floor: f64,
    ) -> Result<Option<ShiftMatch>> {
        self.best_shift_near_at_least(a, b, &[0], max_shift, floor)
    }

    /// [`Self::best_shift_at_least`] round each of `centres` in turn: the shifts
    /// `c + s` for `s` in the order 0, −1, +1, …, `±max_shift` (wrapped into
    /// `[−W/2, W/2)`, each tried once). For a query facing any way: the centres are the
    /// coarse headings [`crate::core::rotation`] proposes. With `centres = [0]` it is
    /// `best_shift_at_least`, shift for shift.
    pub fn best_shift_near_at_least(
        &mut self,
        a: &PreparedView,
        b: &GrayImage,
        centres: &[i32],
        max_shift: usize,
        floor: f64,
    ) -> Result<Option<ShiftMatch>> {
        check_sizes(a.width, a.height, b.width(), b.height())?;
        if floor.is_nan() {
            return Err(PerceptionError::param("floor", floor, "must not be NaN"));
        }
        self.prepare_b(b);
        let w = self.w as i32;
        let wrap = |s: i32| {
            let s = s.rem_euclid(w);
            if s >= w - w / 2 { s - w } else { s }
        };
        let mut tried: Vec<i32> = Vec::new();
        let mut best: Option<ShiftMatch> = None;
        for &c in centres {
            for d in shift_order(max_shift, self.w) {
                let shift = wrap(c + d);
                if tried.contains(&shift) {
                    continue;
                }
                tried.push(shift);
                let bar = best.map_or(floor, |b| b.score.max(floor));
                if let Some(score) = self.eval_shift(a, shift, bar)
                    && score >= bar
                    && best.is_none_or(|b| score > b.score)
                {
                    best = Some(ShiftMatch { score, shift });
                }
            }
        }
        Ok(best)
    }

    /// Every shift's score in full, in the search order 0, −1, +1, −2, +2, … (the
    /// SSIM profile over the heading error); `out` is cleared first.
    pub fn shift_profile(
        &mut self,
        a: &PreparedView,
        b: &GrayImage,
        max_shift: usize,
        out: &mut Vec<(i32, f64)>,
    ) -> Result<()> {
        check_sizes(a.width, a.height, b.width(), b.height())?;
        self.prepare_b(b);
        out.clear();
        for shift in shift_order(max_shift, self.w) {
            let score = self
                .eval_shift(a, shift, f64::NEG_INFINITY)
                .expect("never pruned");
            out.push((shift, score));
        }
        Ok(())
    }

    /// Lays out b (duplicated rows) and its circular window statistics.
    fn prepare_b(&mut self, b: &GrayImage) {
        let (w, h) = (b.width(), b.height());
        self.w = w;
        self.h = h;
        self.bext.resize(2 * w * h, 0);
        for (dst, src) in self
            .bext
            .chunks_exact_mut(2 * w)
            .zip(b.pixels().chunks_exact(w))
        {
            dst[..w].copy_from_slice(src);
            dst[w..].copy_from_slice(src);
        }
        self.bstats.reset(h - EDGE, 2 * w - EDGE);
        self.vxy.resize(w, 0);
        self.hxy.resize(w - EDGE, 0);
        self.terms.resize(w - EDGE, 0.0);
    }

    /// Mean SSIM of `a` against `roll(b, shift)`; `None` once it provably cannot reach
    /// `bar`. Requires `prepare_b`.
    #[allow(unsafe_code)]
    fn eval_shift(&mut self, a: &PreparedView, shift: i32, bar: f64) -> Option<f64> {
        match self.kernel {
            Kernel::Portable => self.eval_shift_impl(a, shift, bar),
            // SAFETY: `Kernel::Avx2` is chosen only when the CPU reports AVX2.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { self.eval_shift_avx2(a, shift, bar) },
        }
    }

    /// [`Self::eval_shift_impl`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn eval_shift_avx2(&mut self, a: &PreparedView, shift: i32, bar: f64) -> Option<f64> {
        self.eval_shift_impl(a, shift, bar)
    }

    /// The kernel's body, inlined (with everything it calls) into each instruction set's
    /// entry point.
    #[inline(always)]
    fn eval_shift_impl(&mut self, a: &PreparedView, shift: i32, bar: f64) -> Option<f64> {
        let (w, h) = (self.w, self.h);
        let (wv, hv) = (w - EDGE, h - EDGE);
        // roll(b, s)[c] = b[(c − s) mod w] = bext[c + off].
        let off = (-(shift as i64)).rem_euclid(w as i64) as usize;
        let total = (wv * hv) as f64;
        // Abandon when acc + remaining < bar·total (minus a rounding margin).
        let target = bar * total - 1e-9 * total;
        let (c1n, c2n) = (self.c1n, self.c2n);
        let ap = &a.pixels;
        let mut acc = 0.0;
        for i in 0..hv {
            if self.bstats.rows == i {
                self.bstats.next_row(&self.bext, 2 * w);
            }
            let bext = &self.bext;
            let vxy = &mut self.vxy;
            if i == 0 {
                vxy.fill(0);
                for r in 0..WIN {
                    let ar = &ap[r * w..(r + 1) * w];
                    let br = &bext[r * 2 * w + off..][..w];
                    for ((v, &x), &y) in vxy.iter_mut().zip(ar).zip(br) {
                        *v += i32::from(x) * i32::from(y);
                    }
                }
            } else {
                let (ro, rn) = (i - 1, i + EDGE);
                let ao = &ap[ro * w..(ro + 1) * w];
                let an = &ap[rn * w..(rn + 1) * w];
                let bo = &bext[ro * 2 * w + off..][..w];
                let bn = &bext[rn * 2 * w + off..][..w];
                for ((((v, &xo), &yo), &xn), &yn) in vxy.iter_mut().zip(ao).zip(bo).zip(an).zip(bn)
                {
                    *v += i32::from(xn) * i32::from(yn) - i32::from(xo) * i32::from(yo);
                }
            }
            hsum7(&self.vxy, &mut self.hxy);
            acc += row_sum(
                a.stats.s_row(i),
                a.stats.q_row(i),
                &self.bstats.s_row(i)[off..off + wv],
                &self.bstats.q_row(i)[off..off + wv],
                &self.hxy,
                &mut self.terms,
                c1n,
                c2n,
            );
            if bar > f64::NEG_INFINITY && acc + (((hv - 1 - i) * wv) as f64) < target {
                self.stats.shifts_pruned += 1;
                self.stats.windows += ((i + 1) * wv) as u64;
                return None;
            }
        }
        self.stats.shifts_full += 1;
        self.stats.windows += (hv * wv) as u64;
        Some(acc / total)
    }
}

/// `SSIM(a, b)` of two 8-bit images with [`SsimParams::U8`] (`data_range = 255`):
/// scikit-image's `structural_similarity(a, b, data_range=255)`. Allocates its scratch;
/// use [`SsimScratch`] in loops.
pub fn ssim(a: &GrayImage, b: &GrayImage) -> Result<f64> {
    ssim_with(a, b, SsimParams::U8)
}

/// [`ssim`] with explicit constants.
pub fn ssim_with(a: &GrayImage, b: &GrayImage, params: SsimParams) -> Result<f64> {
    SsimScratch::new(params)?.ssim_images(a, b)
}

/// `max_s SSIM(a, roll(b, s))` for `s ∈ −max_shift..=max_shift` (8-bit images,
/// `data_range = 255`). Allocates; use [`SsimScratch::best_shift`] with a
/// [`PreparedView`] in loops.
pub fn best_shift_ssim(a: &GrayImage, b: &GrayImage, max_shift: usize) -> Result<ShiftMatch> {
    SsimScratch::new(SsimParams::U8)?.best_shift_images(a, b, max_shift)
}

/// SSIM of two float images (row-major, `width × height`) with an explicit
/// `data_range` (e.g. [`SsimParams::UNIT_FLOAT`] for [0, 1]); the same definition as the
/// 8-bit kernel, computed in f64 the way scikit-image does (means, then
/// `cov_norm·(E[xy] − E[x]E[y])`). This is the general (slower, allocating) path.
pub fn ssim_f64(
    a: &[f64],
    b: &[f64],
    width: usize,
    height: usize,
    params: SsimParams,
) -> Result<f64> {
    params.validate()?;
    let n = crate::core::gray::checked_len(width, height, 1)?;
    for img in [a, b] {
        if img.len() != n {
            return Err(PerceptionError::BufferLength {
                expected: n,
                actual: img.len(),
                width,
                height,
                channels: 1,
            });
        }
    }
    check_window(width, height)?;
    let (wv, hv) = (width - EDGE, height - EDGE);
    // Vertical 7-sums of x, y, x², y², xy per (window row, column), then horizontal.
    let fields = |f: &dyn Fn(f64, f64) -> f64| -> Vec<f64> {
        let mut v = vec![0.0; hv * width];
        for i in 0..hv {
            for c in 0..width {
                let mut s = 0.0;
                for r in i..i + WIN {
                    s += f(a[r * width + c], b[r * width + c]);
                }
                v[i * width + c] = s;
            }
        }
        let mut out = vec![0.0; hv * wv];
        for i in 0..hv {
            for j in 0..wv {
                out[i * wv + j] = v[i * width + j..i * width + j + WIN].iter().sum();
            }
        }
        out
    };
    let sx = fields(&|x, _| x);
    let sy = fields(&|_, y| y);
    let sxx = fields(&|x, _| x * x);
    let syy = fields(&|_, y| y * y);
    let sxy = fields(&|x, y| x * y);
    let np = f64::from(NP);
    let cov_norm = np / (np - 1.0);
    let (c1, c2) = (params.c1(), params.c2());
    let mut acc = 0.0;
    for k in 0..hv * wv {
        let (ux, uy) = (sx[k] / np, sy[k] / np);
        let vx = cov_norm * (sxx[k] / np - ux * ux);
        let vy = cov_norm * (syy[k] / np - uy * uy);
        let vxy = cov_norm * (sxy[k] / np - ux * uy);
        let a1 = 2.0 * ux * uy + c1;
        let a2 = 2.0 * vxy + c2;
        let b1 = ux * ux + uy * uy + c1;
        let b2 = vx + vy + c2;
        acc += (a1 * a2) / (b1 * b2);
    }
    Ok(acc / (hv * wv) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo_random(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        GrayImage::from_fn(w, h, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u8
        })
        .unwrap()
    }

    /// A smooth image with some texture, so SSIM against shifts is informative.
    fn scene(w: usize, h: usize, seed: u64) -> GrayImage {
        let noise = pseudo_random(w, h, seed);
        GrayImage::from_fn(w, h, |x, y| {
            let t = x as f64 / w as f64 * std::f64::consts::TAU;
            let v = 120.0
                + 60.0 * (3.0 * t + seed as f64).sin()
                + 40.0 * (7.0 * t).cos() * (y as f64 / 9.0).sin()
                + 0.2 * f64::from(noise.pixels()[y * w + x]);
            v.clamp(0.0, 255.0) as u8
        })
        .unwrap()
    }

    fn to_f64(img: &GrayImage) -> Vec<f64> {
        img.pixels().iter().map(|&v| f64::from(v) / 255.0).collect()
    }

    #[test]
    fn identical_images_score_exactly_one() {
        for (w, h) in [(7, 7), (256, 64), (37, 23)] {
            let a = pseudo_random(w, h, 3);
            assert_eq!(ssim(&a, &a).unwrap(), 1.0);
        }
        let flat = GrayImage::filled(16, 9, 77).unwrap();
        assert_eq!(ssim(&flat, &flat).unwrap(), 1.0);
    }

    #[test]
    fn symmetric_bit_for_bit() {
        let a = scene(64, 32, 1);
        let b = pseudo_random(64, 32, 2);
        assert_eq!(ssim(&a, &b).unwrap(), ssim(&b, &a).unwrap());
    }

    #[test]
    fn integer_kernel_agrees_with_float_path() {
        for (w, h, s) in [(256, 64, 5), (37, 23, 6), (7, 7, 7), (8, 30, 8)] {
            let a = scene(w, h, s);
            let b = pseudo_random(w, h, s + 100);
            let c = a.rolled(3);
            for other in [&b, &c] {
                let fast = ssim(&a, other).unwrap();
                let float =
                    ssim_f64(&to_f64(&a), &to_f64(other), w, h, SsimParams::UNIT_FLOAT).unwrap();
                assert!((fast - float).abs() < 1e-12, "{w}x{h}: {fast} vs {float}");
            }
        }
    }

    /// The AVX2 build of the kernel gives the portable build's every score bit for bit
    /// (every shift in full, and the pruned search's answers), on sizes whose window rows
    /// are and are not a multiple of the vector width.
    #[test]
    fn every_kernel_build_scores_bit_for_bit_alike() {
        let kernels = [Kernel::Portable, Kernel::detect()];
        if kernels[1] == Kernel::Portable {
            eprintln!("this CPU has no AVX2: only the portable kernel to compare");
        }
        for (w, h, seed) in [
            (256, 64, 1),
            (64, 16, 2),
            (37, 23, 3),
            (7, 7, 4),
            (101, 9, 5),
        ] {
            let a = PreparedView::new(&scene(w, h, seed)).unwrap();
            let near = GrayImage::from_fn(w, h, |x, y| {
                let v = scene(w, h, seed).rolled(3).get(x, y).unwrap();
                v.saturating_add(pseudo_random(w, h, seed + 10).get(x, y).unwrap() % 16)
            })
            .unwrap();
            for b in [pseudo_random(w, h, seed + 20), near] {
                let runs: Vec<_> = kernels
                    .iter()
                    .map(|&k| {
                        let mut sc = SsimScratch::new(SsimParams::U8).unwrap();
                        sc.kernel = k;
                        let mut profile = Vec::new();
                        sc.shift_profile(&a, &b, 9, &mut profile).unwrap();
                        let pruned: Vec<_> = [0.0, 0.3, 0.6, 0.9]
                            .map(|f| sc.best_shift_at_least(&a, &b, 9, f).unwrap())
                            .into();
                        (profile, pruned, sc.stats())
                    })
                    .collect();
                let bits = |p: &[(i32, f64)]| -> Vec<(i32, u64)> {
                    p.iter().map(|&(s, v)| (s, v.to_bits())).collect()
                };
                assert_eq!(bits(&runs[0].0), bits(&runs[1].0), "{w}x{h} profile");
                assert_eq!(runs[0].1, runs[1].1, "{w}x{h} pruned answers");
                assert_eq!(runs[0].2, runs[1].2, "{w}x{h} work done");
                assert!(runs[0].0.iter().all(|&(_, v)| v.is_finite() && v <= 1.0));
            }
        }
    }

    #[test]
    fn shift_search_equals_brute_force_over_rolls() {
        let a = scene(64, 16, 9);
        let b = pseudo_random(64, 16, 10);
        let noisy_roll = GrayImage::from_fn(64, 16, |x, y| {
            a.rolled(-4).get(x, y).unwrap() / 2 + b.get(x, y).unwrap() / 4
        })
        .unwrap();
        for other in [&b, &noisy_roll] {
            let m = 6;
            let mut brute = ShiftMatch {
                score: f64::NEG_INFINITY,
                shift: 0,
            };
            for k in 0..=m {
                for s in if k == 0 { vec![0] } else { vec![-k, k] } {
                    let v = ssim(&a, &other.rolled(s as isize)).unwrap();
                    if v > brute.score {
                        brute = ShiftMatch { score: v, shift: s };
                    }
                }
            }
            let got = best_shift_ssim(&a, other, m as usize).unwrap();
            assert_eq!(got.shift, brute.shift);
            assert!((got.score - brute.score).abs() < 1e-15);
        }
        assert_eq!(best_shift_ssim(&a, &noisy_roll, 6).unwrap().shift, 4);
    }

    #[test]
    fn finds_a_known_circular_shift() {
        let a = scene(256, 64, 4);
        for k in [-8isize, -3, 0, 1, 7] {
            let m = best_shift_ssim(&a, &a.rolled(k), 8).unwrap();
            assert_eq!(m.shift as isize, -k);
            assert_eq!(m.score, 1.0);
        }
        // Beyond the search range the exact shift is not found.
        assert!(best_shift_ssim(&a, &a.rolled(12), 8).unwrap().score < 1.0);
    }

    #[test]
    fn large_max_shift_is_clamped_and_covers_every_column_once() {
        let a = scene(16, 8, 2);
        let mut scratch = SsimScratch::new(SsimParams::U8).unwrap();
        let pa = PreparedView::new(&a).unwrap();
        let m = scratch.best_shift(&pa, &a.rolled(8), 100).unwrap();
        assert_eq!(m.score, 1.0);
        assert_eq!(m.shift.rem_euclid(16), 8);
        let st = scratch.stats();
        assert_eq!(st.shifts_full + st.shifts_pruned, 16);
        let mut profile = Vec::new();
        scratch
            .shift_profile(&pa, &a.rolled(8), 100, &mut profile)
            .unwrap();
        let shifts: Vec<i32> = profile.iter().map(|p| p.0).collect();
        assert_eq!(
            shifts,
            [0, -1, 1, -2, 2, -3, 3, -4, 4, -5, 5, -6, 6, -7, 7, -8]
        );
        assert_eq!(profile[15].1, 1.0);
        assert!(profile[..15].iter().all(|p| p.1 < 1.0));
    }

    #[test]
    fn pruned_search_is_exact_above_the_floor() {
        let a = scene(128, 32, 11);
        let near = GrayImage::from_fn(128, 32, |x, y| {
            a.rolled(2)
                .get(x, y)
                .unwrap()
                .saturating_add((x * y % 7) as u8)
        })
        .unwrap();
        let far = pseudo_random(128, 32, 12);
        let pa = PreparedView::new(&a).unwrap();
        let mut s = SsimScratch::new(SsimParams::U8).unwrap();
        let exact = s.best_shift(&pa, &near, 8).unwrap();
        let pruned = s.best_shift_at_least(&pa, &near, 8, 0.7).unwrap().unwrap();
        assert_eq!(exact, pruned);
        assert!(exact.score > 0.7);
        s.reset_stats();
        assert_eq!(s.best_shift_at_least(&pa, &far, 8, 0.7).unwrap(), None);
        let st = s.stats();
        assert_eq!(st.shifts_full, 0);
        assert_eq!(st.shifts_pruned, 17);
        assert!(st.windows < 17 * 122 * 26 / 2, "{st:?}");
    }

    #[test]
    fn size_errors() {
        let a = GrayImage::filled(10, 10, 0).unwrap();
        let b = GrayImage::filled(10, 9, 0).unwrap();
        assert!(matches!(
            ssim(&a, &b),
            Err(PerceptionError::SizeMismatch { .. })
        ));
        let small = GrayImage::filled(6, 10, 0).unwrap();
        assert!(matches!(
            ssim(&small, &small),
            Err(PerceptionError::TooSmall { width: 6, .. })
        ));
        assert!(ssim_f64(&[0.0; 49], &[0.0; 48], 7, 7, SsimParams::UNIT_FLOAT).is_err());
        assert!(
            SsimScratch::new(SsimParams {
                data_range: 0.0,
                ..SsimParams::U8
            })
            .is_err()
        );
    }

    #[test]
    fn scratch_reuse_across_sizes() {
        let mut s = SsimScratch::new(SsimParams::U8).unwrap();
        let a = scene(64, 32, 1);
        let b = scene(64, 32, 2);
        let r1 = s.ssim_images(&a, &b).unwrap();
        let c = scene(20, 9, 1);
        let d = scene(20, 9, 2);
        let r2 = s.ssim_images(&c, &d).unwrap();
        assert_eq!(s.ssim_images(&a, &b).unwrap(), r1);
        assert_eq!(ssim(&c, &d).unwrap(), r2);
    }
}

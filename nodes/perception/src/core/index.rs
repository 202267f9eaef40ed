//! Global view index (issue 9): a compact descriptor per stored view and a bounded
//! nearest-candidate search over them, so a view that matches nothing nearby is checked
//! by SSIM against `K` candidates instead of every stored view.
//!
//! # Descriptor
//!
//! A working image (`W × H`, heading-normalised, see [`crate::core::panorama`]) is normalised to
//! zero mean and unit standard deviation over all its pixels, split into `B = min(8, H)`
//! horizontal bands (band `b` = rows `[b·H/B, (b+1)·H/B)`), and each band is averaged into
//! a profile over the `W` columns. The descriptor holds, per band, the profile's mean and
//! the amplitudes `|X_k| / W` of its first `F = min(16, W/2) − 1` harmonics (`k = 1..=F`):
//! `B·(F+1)` bytes, 128 at 256×64.
//!
//! Why this signature:
//! - **Shift invariance.** The matcher searches circular column shifts (a yaw error rolls
//!   the working image); rolling an image rolls every band profile, which multiplies each
//!   harmonic by a phase and leaves its amplitude unchanged: the descriptor of
//!   `img.rolled(s)` equals that of `img` for every `s` (up to float rounding before
//!   quantisation). It is invariant to more shifts than the matcher searches, which only
//!   admits extra candidates (checked by SSIM), never loses one.
//! - **Brightness and contrast invariance** from the normalisation, as SSIM is nearly
//!   invariant to a global gain/offset.
//! - **Structure**: bands keep the vertical layout (floor, walls, shelves, ceiling) and
//!   the harmonics the horizontal one down to a period of `W/F` columns (16 at 256), which
//!   is what separates places; finer detail is left to SSIM.
//! - **Cheap**: `B·W·F` multiply-adds to describe (on store and on a query), one byte per
//!   value, and an L1 distance over bytes that the compiler vectorises.
//!
//! Quantisation: the band mean `m` (in standard deviations) → `clamp(128 + 48·m)`; an
//! amplitude `a` → `round(255·sqrt(min(a / 0.5, 1)))` (the square root spreads the many
//! small high-frequency amplitudes over more codes; `a ≤ 0.5` holds for a profile of unit
//! variance up to a handful of dominant harmonics).
//!
//! The index stores only descriptors (no images), so the full views can live elsewhere
//! (on disk) while the index stays in memory.

use std::collections::BinaryHeap;

use crate::core::error::{PerceptionError, Result};
use crate::core::gray::GrayImage;

/// Identifier of an indexed view (the position it was pushed at), the matcher's
/// [`crate::ViewId`].
pub type IndexId = u32;

/// Bands at most (rows are grouped into this many horizontal bands).
pub const MAX_BANDS: usize = 8;
/// Harmonics per band at most, the mean included.
pub const MAX_HARMONICS: usize = 16;

/// Computes descriptors of `width × height` images (reusable tables and buffers).
#[derive(Debug, Clone)]
pub struct Describer {
    width: usize,
    height: usize,
    bands: usize,
    /// Harmonics per band, the mean included.
    harmonics: usize,
    /// `cos(2πkc/W)`, `sin(2πkc/W)` for `k = 1..harmonics`, row-major by `k`.
    cos: Vec<f32>,
    sin: Vec<f32>,
    profile: Vec<f32>,
}

impl Describer {
    /// A describer for `width × height` images (at least 2×1).
    pub fn new(width: usize, height: usize) -> Result<Self> {
        if width < 2 || height == 0 {
            return Err(PerceptionError::param(
                "index image size",
                format!("{width}×{height}"),
                "needs at least 2 columns and 1 row",
            ));
        }
        let bands = MAX_BANDS.min(height);
        let harmonics = MAX_HARMONICS.min(width / 2);
        let (mut cos, mut sin) = (Vec::new(), Vec::new());
        for k in 1..harmonics {
            for c in 0..width {
                let a = std::f64::consts::TAU * (k * c % width) as f64 / width as f64;
                cos.push(a.cos() as f32);
                sin.push(a.sin() as f32);
            }
        }
        Ok(Self {
            width,
            height,
            bands,
            harmonics,
            cos,
            sin,
            profile: vec![0.0; width],
        })
    }

    /// Bytes of one descriptor.
    pub fn len(&self) -> usize {
        self.bands * self.harmonics
    }
    /// Never true (a descriptor has at least one byte); for clippy's `len` convention.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Writes the descriptor of `img` into `out` (resized to [`Describer::len`]).
    pub fn describe(&mut self, img: &GrayImage, out: &mut Vec<u8>) -> Result<()> {
        if (img.width(), img.height()) != (self.width, self.height) {
            return Err(PerceptionError::SizeMismatch {
                a_width: self.width,
                a_height: self.height,
                b_width: img.width(),
                b_height: img.height(),
            });
        }
        out.clear();
        let (w, h) = (self.width, self.height);
        let (mean, std) = img.mean_std();
        let inv = if std > 1e-9 { 1.0 / std } else { 0.0 };
        for b in 0..self.bands {
            let (r0, r1) = (b * h / self.bands, (b + 1) * h / self.bands);
            self.profile.fill(0.0);
            for y in r0..r1 {
                for (p, &v) in self.profile.iter_mut().zip(img.row(y)) {
                    *p += f32::from(v);
                }
            }
            let rows = (r1 - r0) as f64;
            let (scale, offset) = ((inv / rows) as f32, (mean * inv) as f32);
            let mut m = 0.0f64;
            for p in &mut self.profile {
                *p = *p * scale - offset;
                m += f64::from(*p);
            }
            m /= w as f64;
            out.push((128.0 + 48.0 * m).round().clamp(0.0, 255.0) as u8);
            for k in 0..self.harmonics - 1 {
                let (cs, sn) = (&self.cos[k * w..(k + 1) * w], &self.sin[k * w..(k + 1) * w]);
                let (mut re, mut im) = (0.0f32, 0.0f32);
                for ((&p, &c), &s) in self.profile.iter().zip(cs).zip(sn) {
                    re += p * c;
                    im += p * s;
                }
                let a = f64::from(re.hypot(im)) / w as f64;
                out.push((255.0 * (a / 0.5).min(1.0).sqrt()).round() as u8);
            }
        }
        Ok(())
    }
}

/// L1 distance between two descriptors of the same length.
#[inline(always)]
pub fn distance(a: &[u8], b: &[u8]) -> u32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| u32::from(x.abs_diff(y)))
        .sum()
}

/// Descriptors of all indexed views, one flat buffer (`len` bytes each).
#[derive(Debug, Clone)]
pub struct GlobalIndex {
    len: usize,
    data: Vec<u8>,
    heap: BinaryHeap<(u32, IndexId)>,
    /// Threads that scan side by side (at least 1), each its own share of the buffer.
    threads: usize,
}

/// Descriptors below which a scan stays on one thread: under about 20,000 the scan
/// takes less than 0.15 ms, and a second thread would add its start-up (tens of µs) to
/// win less than that.
pub const PARALLEL_SCAN_MIN: usize = 20_000;

impl GlobalIndex {
    /// An empty index of descriptors of `descriptor_len` bytes (≥ 1), scanned on one
    /// thread ([`Self::set_threads`] for more).
    pub fn new(descriptor_len: usize) -> Result<Self> {
        if descriptor_len == 0 {
            return Err(PerceptionError::param(
                "descriptor_len",
                descriptor_len,
                "must be > 0",
            ));
        }
        Ok(Self {
            len: descriptor_len,
            data: Vec::new(),
            heap: BinaryHeap::new(),
            threads: 1,
        })
    }

    /// Threads that scan side by side once the index holds [`PARALLEL_SCAN_MIN`]
    /// descriptors (≥ 1). The answer does not depend on it: each thread keeps the `k`
    /// nearest of its share, and the `k` nearest of those are the `k` nearest of all
    /// (distance, then id: the order a single scan keeps).
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        if threads == 0 {
            return Err(PerceptionError::param("threads", threads, "must be >= 1"));
        }
        self.threads = threads;
        Ok(())
    }

    /// Number of indexed views.
    pub fn len(&self) -> usize {
        self.data.len() / self.len
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// Bytes held per indexed view (the descriptor).
    pub fn bytes_per_view(&self) -> usize {
        self.len
    }
    /// The descriptor of `id`.
    pub fn descriptor(&self, id: IndexId) -> Option<&[u8]> {
        let i = id as usize;
        (i < self.len()).then(|| &self.data[i * self.len..(i + 1) * self.len])
    }

    /// Appends a descriptor; returns its id (0, 1, 2, …).
    pub fn push(&mut self, descriptor: &[u8]) -> Result<IndexId> {
        if descriptor.len() != self.len {
            return Err(PerceptionError::param(
                "descriptor length",
                descriptor.len(),
                "differs from the index's descriptor length",
            ));
        }
        let id = IndexId::try_from(self.len())
            .map_err(|_| PerceptionError::param("index size", self.len(), "at most 2^32 views"))?;
        self.data.extend_from_slice(descriptor);
        Ok(id)
    }

    /// The `k` indexed views nearest to `query` (L1), skipping those for which `skip`
    /// is true, into `out` as `(distance, id)`, nearest first (ties: lower id first).
    pub fn nearest(
        &mut self,
        query: &[u8],
        k: usize,
        skip: impl Fn(IndexId) -> bool + Sync,
        out: &mut Vec<(u32, IndexId)>,
    ) -> Result<()> {
        if query.len() != self.len {
            return Err(PerceptionError::param(
                "query descriptor length",
                query.len(),
                "differs from the index's descriptor length",
            ));
        }
        out.clear();
        if k == 0 {
            return Ok(());
        }
        let n = self.len();
        let threads = if n >= PARALLEL_SCAN_MIN {
            self.threads.min(n)
        } else {
            1
        };
        // Shares of whole descriptors; the first stays on the caller's thread.
        let per = n.div_ceil(threads);
        let (len, data, heap) = (self.len, &self.data, &mut self.heap);
        let skip = &skip;
        let part = |t: usize, heap: &mut BinaryHeap<(u32, IndexId)>| {
            let first = t * per;
            let end = (first + per).min(n);
            let share = Share {
                data: &data[first * len..end * len],
                len,
                base: first as IndexId,
                query,
                k,
            };
            scan_share(share, skip, heap);
        };
        if threads == 1 {
            part(0, heap);
        } else {
            std::thread::scope(|scope| {
                let others: Vec<_> = (1..threads)
                    .map(|t| {
                        scope.spawn(move || {
                            let mut h = BinaryHeap::with_capacity(k + 1);
                            part(t, &mut h);
                            h
                        })
                    })
                    .collect();
                part(0, heap);
                for o in others {
                    for e in o.join().expect("a descriptor scan thread panicked") {
                        keep(heap, k, e);
                    }
                }
            });
        }
        out.extend(self.heap.drain());
        out.sort_unstable();
        Ok(())
    }
}

/// Keeps in `heap` the `k` smallest `(distance, id)` pairs it has been given.
#[inline(always)]
fn keep(heap: &mut BinaryHeap<(u32, IndexId)>, k: usize, e: (u32, IndexId)) {
    if heap.len() < k {
        heap.push(e);
    } else if heap.peek().is_some_and(|&worst| e < worst) {
        heap.pop();
        heap.push(e);
    }
}

/// One scan's work: a share of the descriptors (`len` bytes each, ids from `base`), the
/// query and how many nearest to keep.
#[derive(Clone, Copy)]
struct Share<'a> {
    data: &'a [u8],
    len: usize,
    base: IndexId,
    query: &'a [u8],
    k: usize,
}

/// The `k` nearest descriptors of the share not skipped, into `heap` (cleared first,
/// unordered). The AVX2 build is used when the CPU has it.
fn scan_share(
    share: Share,
    skip: &impl Fn(IndexId) -> bool,
    heap: &mut BinaryHeap<(u32, IndexId)>,
) {
    heap.clear();
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has just reported AVX2.
        #[allow(unsafe_code)]
        unsafe {
            scan_avx2(share, skip, heap)
        };
        return;
    }
    scan(share, skip, heap);
}

/// [`scan`] compiled for AVX2 (the same integer sums, more bytes per instruction).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn scan_avx2(share: Share, skip: &impl Fn(IndexId) -> bool, heap: &mut BinaryHeap<(u32, IndexId)>) {
    scan(share, skip, heap)
}

/// The `k` nearest descriptors of the share not skipped, into `heap` (unordered). Ids
/// grow along the scan, so a candidate at the worst kept distance is never kept: the
/// heap holds the `k` smallest `(distance, id)`.
#[inline(always)]
fn scan(share: Share, skip: &impl Fn(IndexId) -> bool, heap: &mut BinaryHeap<(u32, IndexId)>) {
    let Share {
        data,
        len,
        base,
        query,
        k,
    } = share;
    for (i, d) in data.chunks_exact(len).enumerate() {
        let dist = distance(query, d);
        if heap.len() == k && heap.peek().is_some_and(|&(worst, _)| dist >= worst) {
            continue;
        }
        let id = base + i as IndexId;
        if skip(id) {
            continue;
        }
        if heap.len() == k {
            heap.pop();
        }
        heap.push((dist, id));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        GrayImage::from_fn(w, h, |x, y| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            // Smooth structure plus noise, like a place.
            let base = 100.0 + 60.0 * ((x as f64 * 0.09 + y as f64 * 0.2).sin());
            (base + (s >> 59) as f64).clamp(0.0, 255.0) as u8
        })
        .unwrap()
    }

    #[test]
    fn descriptor_is_shift_and_gain_invariant() {
        let mut d = Describer::new(256, 64).unwrap();
        assert_eq!(d.len(), 128);
        let img = noise(256, 64, 3);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        d.describe(&img, &mut a).unwrap();
        for s in [-40isize, -8, -1, 1, 5, 8, 100] {
            d.describe(&img.rolled(s), &mut b).unwrap();
            // Equal up to a rounding flip of one code here and there.
            assert!(distance(&a, &b) <= 4, "shift {s}: {}", distance(&a, &b));
        }
        let brighter = GrayImage::from_fn(256, 64, |x, y| {
            (f64::from(img.get(x, y).unwrap()) * 0.8 + 30.0).round() as u8
        })
        .unwrap();
        d.describe(&brighter, &mut b).unwrap();
        assert!(distance(&a, &b) <= 32, "{}", distance(&a, &b));
        // A different image is far.
        let other = GrayImage::from_fn(256, 64, |x, y| ((x * 7 + y * 3) % 200) as u8).unwrap();
        d.describe(&other, &mut b).unwrap();
        assert!(distance(&a, &b) > 500, "{}", distance(&a, &b));
    }

    #[test]
    fn small_and_flat_images_and_errors() {
        let mut d = Describer::new(7, 7).unwrap();
        assert_eq!(d.len(), 7 * 3);
        let mut out = Vec::new();
        d.describe(&GrayImage::filled(7, 7, 9).unwrap(), &mut out)
            .unwrap();
        assert_eq!(out.len(), 21);
        assert!(out.chunks(3).all(|c| c == [128, 0, 0]), "{out:?}");
        assert!(matches!(
            d.describe(&GrayImage::filled(8, 7, 0).unwrap(), &mut out),
            Err(PerceptionError::SizeMismatch { .. })
        ));
        assert!(Describer::new(1, 7).is_err());
        assert!(GlobalIndex::new(0).is_err());
        let mut ix = GlobalIndex::new(21).unwrap();
        assert!(ix.push(&[0; 20]).is_err());
        assert!(ix.nearest(&[0; 22], 3, |_| false, &mut Vec::new()).is_err());
    }

    /// The AVX2 build of the scan finds the portable build's candidates, in the same order.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_scan_finds_the_same_candidates() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("this CPU has no AVX2: nothing to compare");
            return;
        }
        let mut d = Describer::new(64, 16).unwrap();
        let mut ix = GlobalIndex::new(d.len()).unwrap();
        let mut v = Vec::new();
        for i in 0..500 {
            d.describe(&noise(64, 16, 3000 + i % 350), &mut v).unwrap();
            ix.push(&v).unwrap();
        }
        d.describe(&noise(64, 16, 3007), &mut v).unwrap();
        for k in [1, 16, 600] {
            let skip = |id: IndexId| id % 7 == 3;
            let mut heap = BinaryHeap::new();
            let share = Share {
                data: &ix.data,
                len: ix.len,
                base: 0,
                query: &v,
                k,
            };
            scan(share, &skip, &mut heap);
            let mut portable: Vec<_> = heap.drain().collect();
            // SAFETY: AVX2 was detected above.
            #[allow(unsafe_code)]
            unsafe {
                scan_avx2(share, &skip, &mut heap)
            };
            let mut avx2: Vec<_> = heap.drain().collect();
            portable.sort_unstable();
            avx2.sort_unstable();
            assert_eq!(portable, avx2, "k = {k}");
            assert_eq!(portable.len(), k.min(500 - 71));
            // The query's picture is stored twice (ids 7 and 357): both at distance 0.
            assert_eq!(portable[..k.min(2)], [(0, 7), (0, 357)][..k.min(2)]);
        }
    }

    #[test]
    fn nearest_equals_a_full_sort() {
        let mut d = Describer::new(64, 16).unwrap();
        let mut ix = GlobalIndex::new(d.len()).unwrap();
        let mut descs = Vec::new();
        for i in 0..200 {
            let mut v = Vec::new();
            d.describe(&noise(64, 16, 1000 + i), &mut v).unwrap();
            assert_eq!(ix.push(&v).unwrap(), i as IndexId);
            descs.push(v);
        }
        assert_eq!(ix.len(), 200);
        assert_eq!(ix.descriptor(7), Some(descs[7].as_slice()));
        let q = &descs[42];
        let skip = |id: IndexId| id.is_multiple_of(5);
        let mut all: Vec<(u32, IndexId)> = descs
            .iter()
            .enumerate()
            .filter(|&(i, _)| !skip(i as IndexId))
            .map(|(i, v)| (distance(q, v), i as IndexId))
            .collect();
        all.sort_unstable();
        let mut out = Vec::new();
        for k in [0, 1, 10, 160, 500] {
            ix.nearest(q, k, skip, &mut out).unwrap();
            assert_eq!(out, all[..k.min(all.len())], "k = {k}");
        }
        assert_eq!(out[0], (0, 42));
    }

    /// Scanned side by side, the index keeps the single scan's answer, ties included:
    /// descriptors of a few values, so many distances are equal and the ids decide.
    #[test]
    fn threads_change_nothing_in_the_answer() {
        let len = 12;
        let n = PARALLEL_SCAN_MIN * 2 + 37;
        let mut ix = GlobalIndex::new(len).unwrap();
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut descs = Vec::new();
        for _ in 0..n {
            let v: Vec<u8> = (0..len)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 62) as u8
                })
                .collect();
            ix.push(&v).unwrap();
            descs.push(v);
        }
        let q = vec![1u8; len];
        let skip = |id: IndexId| id % 7 == 3;
        let mut all: Vec<(u32, IndexId)> = descs
            .iter()
            .enumerate()
            .filter(|&(i, _)| !skip(i as IndexId))
            .map(|(i, v)| (distance(&q, v), i as IndexId))
            .collect();
        all.sort_unstable();
        let mut out = Vec::new();
        for threads in [1, 2, 3, 8] {
            ix.set_threads(threads).unwrap();
            for k in [1, 16, 500] {
                ix.nearest(&q, k, skip, &mut out).unwrap();
                assert_eq!(out, all[..k], "{threads} threads, k = {k}");
            }
        }
        assert!(ix.set_threads(0).is_err());
    }
}

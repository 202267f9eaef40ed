//! Coarse heading between two panoramas: which column shifts could align a stored view
//! with a query taken facing any way.
//!
//! The matcher's SSIM search covers `±max_shift` columns round the heading the agent
//! believes in (its heading error since the view was stored). A robot carried elsewhere
//! without its odometry knowing (kidnapped) also has its heading changed by any angle, so
//! while the agent is lost a view may have to be matched at any shift. Searching all
//! `W` shifts by SSIM costs `W / (2·max_shift + 1)` times a normal comparison (15 at
//! 256 columns); this module proposes a few shifts first, from the images' vertical
//! structure, and SSIM then searches `±max_shift` round each.
//!
//! Each image is cut into `B = min(8, H)` horizontal bands, each band averaged over its
//! rows into a profile over the columns, the profile averaged over groups of `G = 4`
//! columns (64 values at 256 columns) and centred on its mean. The score of a shift `s`
//! (in groups) is the circular cross-correlation summed over bands,
//! `Σ_b Σ_c q_b[c] · v_b[(c − s) mod n]`; the proposals are the best few local maxima, in
//! columns (`s · G`), with `numpy.roll`'s sign (`roll(stored, shift)` aligns with the
//! query, as [`crate::core::ssim::ShiftMatch::shift`]). A group's width (4 columns)
//! is well inside the SSIM search's `±8`, so a proposal's error is absorbed there.

use crate::core::gray::GrayImage;

/// Columns averaged into one value of a profile.
pub const GROUP: usize = 4;
/// Bands at most.
const MAX_BANDS: usize = 8;

/// The band profiles of one image (reusable buffers).
#[derive(Debug, Clone, Default)]
pub struct Profiles {
    bands: usize,
    groups: usize,
    /// `bands × groups`, row-major, each band centred on its mean.
    values: Vec<f32>,
}

impl Profiles {
    /// Computes the profiles of `img` in place. An image narrower than two groups gets
    /// no profile (and no proposal).
    pub fn compute(&mut self, img: &GrayImage) {
        let (w, h) = (img.width(), img.height());
        let groups = w / GROUP;
        let bands = MAX_BANDS.min(h);
        self.bands = bands;
        self.groups = groups;
        self.values.clear();
        if groups < 2 || bands == 0 {
            self.groups = 0;
            return;
        }
        self.values.resize(bands * groups, 0.0);
        let px = img.pixels();
        for b in 0..bands {
            let (r0, r1) = (b * h / bands, (b + 1) * h / bands);
            let out = &mut self.values[b * groups..(b + 1) * groups];
            for y in r0..r1 {
                let row = &px[y * w..y * w + groups * GROUP];
                for (g, v) in out.iter_mut().enumerate() {
                    *v += row[g * GROUP..(g + 1) * GROUP]
                        .iter()
                        .map(|&p| f32::from(p))
                        .sum::<f32>();
                }
            }
            let mean = out.iter().sum::<f32>() / groups as f32;
            for v in out.iter_mut() {
                *v -= mean;
            }
        }
    }

    /// Up to `k` shifts (columns, `numpy.roll`'s sign) that could align `stored` with
    /// `self` (the query), the most likely first: local maxima of the cross-correlation
    /// at least two groups apart. Empty when the sizes differ or an image has no
    /// profile.
    pub fn proposals(&self, stored: &Profiles, k: usize, out: &mut Vec<i32>) {
        out.clear();
        let n = self.groups;
        if n < 2 || stored.groups != n || stored.bands != self.bands || k == 0 {
            return;
        }
        let score = |s: usize| -> f32 {
            let mut acc = 0.0f32;
            for b in 0..self.bands {
                let q = &self.values[b * n..(b + 1) * n];
                let v = &stored.values[b * n..(b + 1) * n];
                // roll(v, s)[c] = v[(c - s) mod n]
                let (head, tail) = v.split_at(n - s);
                acc += q[..s].iter().zip(tail).map(|(a, b)| a * b).sum::<f32>();
                acc += q[s..].iter().zip(head).map(|(a, b)| a * b).sum::<f32>();
            }
            acc
        };
        let scores: Vec<f32> = (0..n).map(score).collect();
        let mut peaks: Vec<(f32, usize)> = (0..n)
            .filter(|&s| {
                let (l, r) = (scores[(s + n - 1) % n], scores[(s + 1) % n]);
                scores[s] >= l && scores[s] >= r
            })
            .map(|s| (scores[s], s))
            .collect();
        peaks.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let w = (n * GROUP) as i32;
        let mut taken: Vec<usize> = Vec::new();
        for (_, s) in peaks {
            if taken.len() == k {
                break;
            }
            let near = taken.iter().any(|&t| {
                let d = s.abs_diff(t);
                d.min(n - d) < 2
            });
            if near {
                continue;
            }
            taken.push(s);
            let cols = (s * GROUP) as i32;
            // Into (−W/2, W/2].
            out.push(if cols > w / 2 { cols - w } else { cols });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A panorama-like image: bands of different texture along the columns.
    fn scene(w: usize, h: usize, seed: u32) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            let a = (x as f64 / w as f64) * std::f64::consts::TAU;
            let band = (y * 4 / h) as f64 + 1.0;
            let v = 128.0
                + 50.0 * (band * a + f64::from(seed)).sin()
                + 30.0 * ((3.0 + band) * a * 1.7 + f64::from(seed) * 0.3).cos()
                + if (x * 7 + seed as usize * 13) % 97 < 9 {
                    40.0
                } else {
                    0.0
                };
            v.clamp(0.0, 255.0) as u8
        })
        .unwrap()
    }

    #[test]
    fn the_first_proposal_finds_a_rolled_view_within_a_group() {
        let img = scene(256, 64, 3);
        let mut q = Profiles::default();
        let mut v = Profiles::default();
        v.compute(&img);
        let mut out = Vec::new();
        for k in [0isize, 5, 37, 100, 128, -70, -3, 201] {
            // The query is the stored view turned: roll(stored, k) aligns with it.
            q.compute(&img.rolled(k));
            q.proposals(&v, 3, &mut out);
            let want = k.rem_euclid(256) as i32;
            let got = out[0].rem_euclid(256);
            let d = (got - want).rem_euclid(256);
            assert!(
                d.min(256 - d) <= GROUP as i32,
                "roll {k}: proposals {out:?}"
            );
        }
    }

    #[test]
    fn proposals_are_distinct_and_in_range() {
        let (a, b) = (scene(256, 64, 1), scene(256, 64, 9));
        let (mut q, mut v) = (Profiles::default(), Profiles::default());
        q.compute(&a);
        v.compute(&b);
        let mut out = Vec::new();
        q.proposals(&v, 4, &mut out);
        assert!(!out.is_empty() && out.len() <= 4, "{out:?}");
        assert!(out.iter().all(|&s| (-127..=128).contains(&s)), "{out:?}");
        for (i, x) in out.iter().enumerate() {
            for y in &out[i + 1..] {
                let d = (x - y).rem_euclid(256);
                assert!(d.min(256 - d) >= 2 * GROUP as i32, "{out:?}");
            }
        }
        // Sizes that differ propose nothing.
        let mut small = Profiles::default();
        small.compute(&scene(128, 64, 1));
        small.proposals(&v, 4, &mut out);
        assert!(out.is_empty());
    }
}

//! What the integration tests share: the working size, a seeded generator, perturbed
//! copies of an image and the photograph set of `fixtures/index_set_256x64.pgm`
//! (`make_fixtures.py`: overlapping crops of 14 photographs stored, re-cropped, noisy,
//! re-lit and rolled queries, unmatched photographs).

use std::path::Path;

use aifnav_perception::GrayImage;
use serde::Deserialize;

/// The working size of the default profile.
pub const W: usize = 256;
pub const H: usize = 64;

/// Deterministic xorshift generator (the tests need no `rand`).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `img` rolled by `roll` columns, times `gain`, plus triangular noise of `±2 noise`.
pub fn perturb(img: &GrayImage, rng: &mut Rng, roll: isize, gain: f64, noise: f64) -> GrayImage {
    let r = img.rolled(roll);
    GrayImage::from_fn(W, H, |x, y| {
        let n = (rng.uniform(-1.0, 1.0) + rng.uniform(-1.0, 1.0)) * noise;
        (f64::from(r.get(x, y).unwrap()) * gain + n)
            .round()
            .clamp(0.0, 255.0) as u8
    })
    .unwrap()
}

#[derive(Deserialize)]
struct IndexSet {
    tile_width: usize,
    tile_height: usize,
    tiles: Vec<Tile>,
}

#[derive(Deserialize)]
struct Tile {
    role: String,
}

/// Every tile of the photograph set and its role (`stored`, `query` or `unmatched`).
pub fn photograph_tiles() -> Vec<(GrayImage, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let set: IndexSet =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index_set.json")).unwrap())
            .unwrap();
    assert_eq!((set.tile_width, set.tile_height), (W, H));
    let atlas =
        GrayImage::from_pgm(&std::fs::read(dir.join("index_set_256x64.pgm")).unwrap()).unwrap();
    assert_eq!(atlas.height(), H * set.tiles.len());
    set.tiles
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let px = atlas.pixels()[i * W * H..(i + 1) * W * H].to_vec();
            (GrayImage::new(W, H, px).unwrap(), t.role)
        })
        .collect()
}

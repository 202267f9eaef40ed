//! SSIM kernel of `aifnav-perception` on the 256×64 working size, on a real photograph
//! pair from the perception fixtures (scikit-image's `camera`, and the same with noise).
//!
//! - `ssim/256x64`: `SsimScratch::ssim_images(a, b)`, both images raw (all window
//!   statistics computed), scratch reused.
//! - `ssim/256x64_prepared`: `a` prepared once (`PreparedView`), as in the matcher.
//! - `best_shift/pm8_*`: `SsimScratch::best_shift` over shifts −8..=+8 (a prepared);
//!   `exact_search` stops a shift as soon as it cannot beat the best so far (same result),
//!   `all_17_shifts` evaluates every shift in full (`shift_profile`).
//! - `matcher/*_1000_views`: `ViewMemory::match_view` of a blurred `chelsea` against a
//!   memory of 1000 photographic views (the four photographs, each at 250 circular
//!   rolls) on a 1 m grid: `local` (not lost: the ≤ 9 views within 1.5 m) and `lost`
//!   (every view, ordered by global statistics, exact pruning on).
//! - `panorama/1024x256_rgb_to_256x64`: `Preprocessor::process_into` (gray, area
//!   resize, rotation by a yaw that is not a whole column).
//!
//! Compare with `nodes/perception/tests/fixtures/time_skimage.py` (scikit-image on the
//! same pair). Run with `cargo bench -p aifnav-bench --bench ssim`.

use std::hint::black_box;

use aifnav_perception::core::ssim::{PreparedView, SsimParams, SsimScratch};
use aifnav_perception::{
    GrayImage, MatcherConfig, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor, ViewMemory,
};
use criterion::{Criterion, criterion_group, criterion_main};

const FIXTURES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../nodes/perception/tests/fixtures/"
);

fn load(name: &str) -> GrayImage {
    let path = format!("{FIXTURES}{name}");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    GrayImage::from_pgm(&bytes).expect("valid PGM")
}

fn bench_ssim(c: &mut Criterion) {
    let a = load("camera_256x64.pgm");
    let b = load("camera_noise_256x64.pgm");
    let rolled = load("camera_roll5_256x64.pgm");
    let mut scratch = SsimScratch::new(SsimParams::U8).unwrap();
    let pa = PreparedView::new(&a).unwrap();

    let mut g = c.benchmark_group("ssim");
    g.bench_function("256x64", |bch| {
        bch.iter(|| scratch.ssim_images(black_box(&a), black_box(&b)).unwrap())
    });
    g.bench_function("256x64_prepared", |bch| {
        bch.iter(|| scratch.ssim(black_box(&pa), black_box(&b)).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("best_shift");
    g.bench_function("pm8_exact_search_noisy", |bch| {
        bch.iter(|| {
            scratch
                .best_shift(black_box(&pa), black_box(&b), 8)
                .unwrap()
        })
    });
    g.bench_function("pm8_exact_search_rolled5", |bch| {
        bch.iter(|| {
            scratch
                .best_shift(black_box(&pa), black_box(&rolled), 8)
                .unwrap()
        })
    });
    let mut profile = Vec::with_capacity(17);
    g.bench_function("pm8_all_17_shifts", |bch| {
        bch.iter(|| {
            scratch
                .shift_profile(black_box(&pa), black_box(&rolled), 8, &mut profile)
                .unwrap();
            profile.len()
        })
    });
    g.finish();
}

fn bench_matcher(c: &mut Criterion) {
    let photos =
        ["camera", "astronaut", "coffee", "chelsea"].map(|n| load(&format!("{n}_256x64.pgm")));
    let query = load("chelsea_blur_256x64.pgm");
    let mut memory = ViewMemory::new(MatcherConfig::default(), 256, 64).unwrap();
    let side = 32;
    for i in 0..1000usize {
        let view = photos[i % 4].rolled((17 * (i / 4)) as isize);
        let pose = [(i % side) as f64, (i / side) as f64];
        memory.insert(&view, Some(pose)).unwrap();
    }
    // chelsea at roll 0 is view 3, stored at (3, 0).
    let at = [3.2, 0.1];
    let r = memory.match_view(&query, at, false).unwrap();
    assert_eq!((r.id, r.is_new), (3, false), "{r:?}");
    let r = memory.match_view(&query, at, true).unwrap();
    assert_eq!((r.id, r.is_new), (3, false), "{r:?}");

    let mut g = c.benchmark_group("matcher");
    g.bench_function("local_1000_views", |bch| {
        bch.iter(|| memory.match_view(black_box(&query), at, false).unwrap())
    });
    g.bench_function("lost_1000_views", |bch| {
        bch.iter(|| memory.match_view(black_box(&query), at, true).unwrap())
    });
    g.finish();
    let local = memory.match_view(&query, at, false).unwrap().stats;
    let lost = memory.match_view(&query, at, true).unwrap().stats;
    eprintln!("local: {local:?}\nlost: {lost:?}");
}

fn bench_panorama(c: &mut Criterion) {
    let (w, h) = (1024, 256);
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| ((i * 7919) % 251) as u8).collect();
    let mut pre = Preprocessor::new(PanoramaConfig::default()).unwrap();
    let mut out = GrayImage::filled(256, 64, 0).unwrap();
    c.bench_function("panorama/1024x256_rgb_to_256x64", |bch| {
        bch.iter(|| {
            let pano = PanoramaRef::new(black_box(&rgb), w, h, PixelFormat::Rgb8).unwrap();
            pre.process_into(pano, black_box(1.234), &mut out).unwrap();
        })
    });
}

criterion_group!(benches, bench_ssim, bench_matcher, bench_panorama);
criterion_main!(benches);

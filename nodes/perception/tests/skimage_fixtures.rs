//! SSIM and preprocessing against scikit-image on real photographs.
//!
//! The inputs (8-bit PGM/PPM) and `expected.json` come from
//! `tests/fixtures/make_fixtures.py` (scikit-image's bundled photographs); this test
//! only reads them, it needs no Python.

use std::path::{Path, PathBuf};

use aifnav_perception::core::ssim::{
    PreparedView, SsimParams, SsimScratch, best_shift_ssim, ssim, ssim_f64,
};
use aifnav_perception::{GrayImage, PanoramaConfig, PanoramaRef, PixelFormat, Preprocessor};
use serde::Deserialize;

#[derive(Deserialize)]
struct Expected {
    skimage_version: String,
    cases: Vec<Case>,
    shift_cases: Vec<ShiftCase>,
    preprocess: Preprocess,
}

#[derive(Deserialize)]
struct Case {
    a: String,
    b: String,
    width: usize,
    height: usize,
    ssim_u8: f64,
    ssim_float: f64,
}

#[derive(Deserialize)]
struct ShiftCase {
    a: String,
    b: String,
    max_shift: usize,
    score: f64,
    shift: i32,
}

#[derive(Deserialize)]
struct Preprocess {
    rgb: String,
    out_width: usize,
    out_height: usize,
    gray: Vec<f64>,
}

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn expected() -> Expected {
    let text = std::fs::read_to_string(dir().join("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("valid expected.json")
}

fn load(name: &str) -> GrayImage {
    let bytes = std::fs::read(dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    GrayImage::from_pgm(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn unit_float(img: &GrayImage) -> Vec<f64> {
    img.pixels().iter().map(|&v| f64::from(v) / 255.0).collect()
}

const TOL: f64 = 1e-6;

#[test]
fn ssim_matches_scikit_image_on_real_photographs() {
    let exp = expected();
    assert!(exp.cases.len() >= 15);
    let mut scratch = SsimScratch::new(SsimParams::U8).unwrap();
    let mut worst: f64 = 0.0;
    for c in &exp.cases {
        let (a, b) = (load(&c.a), load(&c.b));
        assert_eq!((a.width(), a.height()), (c.width, c.height), "{}", c.a);
        let got = ssim(&a, &b).unwrap();
        let again = scratch.ssim_images(&a, &b).unwrap();
        assert_eq!(got, again);
        let float = ssim_f64(
            &unit_float(&a),
            &unit_float(&b),
            c.width,
            c.height,
            SsimParams::UNIT_FLOAT,
        )
        .unwrap();
        for (what, ours, theirs) in [("u8", got, c.ssim_u8), ("float", float, c.ssim_float)] {
            let d = (ours - theirs).abs();
            worst = worst.max(d);
            assert!(
                d < TOL,
                "{} vs {} ({what}): ours {ours}, scikit-image {} {theirs}",
                c.a,
                c.b,
                exp.skimage_version
            );
        }
    }
    eprintln!(
        "{} pairs, worst |ours − scikit-image {}| = {worst:.2e}",
        exp.cases.len(),
        exp.skimage_version
    );
}

#[test]
fn shift_search_matches_scikit_image_over_np_roll() {
    let exp = expected();
    let mut scratch = SsimScratch::new(SsimParams::U8).unwrap();
    for c in &exp.shift_cases {
        let (a, b) = (load(&c.a), load(&c.b));
        let got = best_shift_ssim(&a, &b, c.max_shift).unwrap();
        assert_eq!(got.shift, c.shift, "{} vs {}", c.a, c.b);
        assert!(
            (got.score - c.score).abs() < TOL,
            "{} vs {}: {} vs {}",
            c.a,
            c.b,
            got.score,
            c.score
        );
        let pa = PreparedView::new(&a).unwrap();
        assert_eq!(scratch.best_shift(&pa, &b, c.max_shift).unwrap(), got);
    }
}

#[test]
fn symmetric_on_photographs() {
    let exp = expected();
    for c in &exp.cases {
        let (a, b) = (load(&c.a), load(&c.b));
        assert_eq!(ssim(&a, &b).unwrap(), ssim(&b, &a).unwrap());
        assert_eq!(ssim(&a, &a).unwrap(), 1.0);
    }
}

#[test]
fn preprocessing_matches_rgb2gray_and_downscale_local_mean() {
    let p = expected().preprocess;
    let bytes = std::fs::read(dir().join(&p.rgb)).unwrap();
    let (w, h, ch, data) = aifnav_perception::core::gray::parse_pnm(&bytes).unwrap();
    assert_eq!(ch, 3);
    let mut pre = Preprocessor::new(PanoramaConfig {
        out_width: p.out_width,
        out_height: p.out_height,
        ..PanoramaConfig::default()
    })
    .unwrap();
    // yaw = −π/W (half an input column) makes output column u cover exactly input
    // columns 2u and 2u+1: downscale_local_mean's blocks.
    let yaw = -std::f64::consts::PI / w as f64;
    let img = pre
        .process(
            PanoramaRef::new(data, w, h, PixelFormat::Rgb8).unwrap(),
            yaw,
        )
        .unwrap();
    assert_eq!(pre.working().len(), p.gray.len());
    for (k, (&ours, &theirs)) in pre.working().iter().zip(&p.gray).enumerate() {
        assert!(
            (f64::from(ours) - theirs).abs() < 1e-5,
            "pixel {k}: {ours} vs {theirs}"
        );
        let q = (theirs * 255.0).round() as i32;
        assert!((i32::from(img.pixels()[k]) - q).abs() <= 1, "pixel {k}");
    }
}

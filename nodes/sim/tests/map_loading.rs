//! Nav2 map loading semantics and boundary validation.

use aifnav_sim::core::map::{
    CellState, MapError, MapExtras, MapMode, OccupancyGrid, WRITE_FREE_THRESH,
};
use aifnav_sim::{Pose2, World, load_map};
use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};

/// A binary PGM with `rows` listed top to bottom.
fn pgm(rows: &[&[u8]]) -> Vec<u8> {
    let (w, h) = (rows[0].len(), rows.len());
    let mut out = format!("P5\n{w} {h}\n255\n").into_bytes();
    for r in rows {
        out.extend_from_slice(r);
    }
    out
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

const BASE_YAML: &str = "image: map.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n";

/// Top row: 0 (black), 254 (white), 128 (gray, p = 0.498), 89 (p = 0.651)
/// Middle:  192 (p = 0.247), 191 (p = 0.251), 90 (p = 0.647), 254
/// Bottom:  254, 254, 254, 0
fn test_image() -> Vec<u8> {
    pgm(&[
        &[0, 254, 128, 89],
        &[192, 191, 90, 254],
        &[254, 254, 254, 0],
    ])
}

fn load_with(yaml: &str, image: &[u8]) -> Result<aifnav_sim::core::map::LoadedMap, MapError> {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "map.pgm", image);
    let y = write(dir.path(), "map.yaml", yaml.as_bytes());
    load_map(&y)
}

use CellState::{Free as F, Occupied as O, Unknown as U};

/// States as image rows, top to bottom.
fn rows_top_down(g: &OccupancyGrid) -> Vec<Vec<CellState>> {
    (0..g.height())
        .rev()
        .map(|iy| {
            (0..g.width())
                .map(|ix| g.state(ix as i64, iy as i64))
                .collect()
        })
        .collect()
}

#[test]
fn trinary_thresholds_and_orientation() {
    let m = load_with(BASE_YAML, &test_image()).unwrap();
    let g = &m.grid;
    assert_eq!((g.width(), g.height()), (4, 3));
    assert_eq!(m.meta.mode, MapMode::Trinary);
    assert_eq!(
        rows_top_down(g),
        vec![vec![O, F, U, O], vec![F, U, U, F], vec![F, F, F, O]]
    );
    // nav_msgs values
    assert_eq!(g.data()[g.index(0, 2)], 100);
    assert_eq!(g.data()[g.index(2, 2)], -1);
    assert_eq!(g.data()[g.index(1, 0)], 0);
    // image row 0 is the top (max y): the top-left pixel is cell (0, 2), centred at
    // origin + (0.25, 2.5 * 0.5)
    assert_eq!(g.world_to_cell(1.25, 3.25), Some((0, 2)));
    assert_eq!(g.state_at(1.25, 3.25), O);
    // lower-left pixel's corner is the origin
    assert_eq!(g.world_to_cell(1.01, 2.01), Some((0, 0)));
    assert_eq!(g.world_to_cell(0.99, 2.01), None);
    assert_eq!(g.state_at(0.99, 2.01), U, "outside the map is unknown");
    // bottom-right pixel (black) is cell (3, 0)
    assert_eq!(g.state_at(1.0 + 3.75 * 0.5, 2.0 + 0.25), O);
    assert_eq!(g.cell_center(3, 0), (1.0 + 3.5 * 0.5, 2.25));
}

#[test]
fn gray_205_depends_on_free_thresh() {
    // map_saver writes unknown as 205, p = 50/255 = 0.196: Nav2 reads it as *free* when
    // free_thresh is 0.25 (its saver default) and as unknown with ROS 1's 0.196.
    let img = pgm(&[&[205]]);
    assert_eq!(load_with(BASE_YAML, &img).unwrap().grid.cells(), &[F]);
    let yaml = BASE_YAML.replace("free_thresh: 0.25", "free_thresh: 0.196");
    assert_eq!(load_with(&yaml, &img).unwrap().grid.cells(), &[U]);
}

#[test]
fn negate_flips_the_interpretation() {
    let yaml = BASE_YAML.replace("negate: 0", "negate: 1");
    let m = load_with(&yaml, &test_image()).unwrap();
    // p = pixel / 255: 0 -> free, 254 -> occupied, 128 (0.502) -> unknown,
    // 89 (0.349) unknown, 192 (0.753) occupied, 191 (0.749) occupied, 90 (0.353) unknown
    assert_eq!(
        rows_top_down(&m.grid),
        vec![vec![F, O, U, U], vec![O, O, U, O], vec![O, O, O, F]]
    );
    // `negate: true` is accepted as well
    let yaml = BASE_YAML.replace("negate: 0", "negate: true");
    assert!(load_with(&yaml, &test_image()).unwrap().meta.negate);
}

#[test]
fn origin_yaw_rotates_the_map() {
    let yaml = BASE_YAML.replace("[1.0, 2.0, 0.0]", "[1.0, 2.0, 1.5707963267948966]");
    let m = load_with(&yaml, &test_image()).unwrap();
    let g = &m.grid;
    assert!((g.origin().yaw - FRAC_PI_2).abs() < 1e-12);
    // grid x now points along map +y, grid y along map -x
    for iy in 0..3 {
        for ix in 0..4 {
            let (x, y) = g.cell_center(ix, iy);
            let ex = 1.0 - (iy as f64 + 0.5) * 0.5;
            let ey = 2.0 + (ix as f64 + 0.5) * 0.5;
            assert!((x - ex).abs() < 1e-9 && (y - ey).abs() < 1e-9);
            assert_eq!(g.world_to_cell(ex, ey), Some((ix, iy)));
        }
    }
    // the top-left pixel (black) is at map (1 - 1.25, 2.25)
    assert_eq!(g.state_at(-0.25, 2.25), O);
    assert_eq!(g.state_at(0.75, 2.25), F);
}

#[test]
fn png_colour_alpha_and_modes() {
    use image::{GrayAlphaImage, LumaA, Rgb, RgbImage};
    let dir = tempfile::tempdir().unwrap();
    // colour: channels are averaged; pure red has shade 1/3 -> p 0.667 -> occupied
    let mut rgb = RgbImage::new(2, 1);
    rgb.put_pixel(0, 0, Rgb([255, 0, 0]));
    rgb.put_pixel(1, 0, Rgb([255, 255, 240]));
    rgb.save(dir.path().join("c.png")).unwrap();
    let y = write(
        dir.path(),
        "c.yaml",
        BASE_YAML.replace("map.pgm", "c.png").as_bytes(),
    );
    let g = load_map(&y).unwrap().grid;
    assert_eq!((g.state(0, 0), g.state(1, 0)), (O, F));

    // gray + alpha: trinary averages alpha in; scale marks non-opaque unknown
    let mut ga = GrayAlphaImage::new(3, 1);
    ga.put_pixel(0, 0, LumaA([254, 0])); // transparent white: shade 0.747 -> p 0.253
    ga.put_pixel(1, 0, LumaA([254, 255]));
    ga.put_pixel(2, 0, LumaA([115, 255])); // p = 140/255 = 0.549
    ga.save(dir.path().join("a.png")).unwrap();
    let tri = BASE_YAML.replace("map.pgm", "a.png");
    let y = write(dir.path(), "a.yaml", tri.as_bytes());
    let g = load_map(&y).unwrap().grid;
    assert_eq!(g.data(), &[-1, 0, -1]);
    let y = write(
        dir.path(),
        "s.yaml",
        format!("{tri}mode: scale\n").as_bytes(),
    );
    let m = load_map(&y).unwrap();
    assert_eq!(m.meta.mode, MapMode::Scale);
    // scale: rint((0.549 - 0.25) / (0.65 - 0.25) * 100) = 75
    assert_eq!(m.grid.data(), &[-1, 0, 75]);
    assert_eq!(m.grid.cells(), &[U, F, F]);

    // raw: value = round(shade * 255) if in [0, 100]
    let y = write(dir.path(), "r.pgm", &pgm(&[&[0, 50, 100, 101, 255]]));
    let _ = y;
    let yaml = BASE_YAML.replace("map.pgm", "r.pgm") + "mode: raw\n";
    let y = write(dir.path(), "r.yaml", yaml.as_bytes());
    let m = load_map(&y).unwrap();
    assert_eq!(m.grid.data(), &[0, 50, 100, -1, -1]);
    assert_eq!(m.grid.cells(), &[F, F, O, U, U]);
}

#[test]
fn image_path_is_relative_to_the_yaml_and_may_be_absolute() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("maps")).unwrap();
    write(&dir.path().join("maps"), "map.pgm", &test_image());
    let y = write(&dir.path().join("maps"), "m.yaml", BASE_YAML.as_bytes());
    assert!(load_map(&y).is_ok());
    let abs = dir.path().join("maps/map.pgm");
    let yaml = BASE_YAML.replace("map.pgm", abs.to_str().unwrap());
    let y = write(dir.path(), "abs.yaml", yaml.as_bytes());
    assert_eq!(load_map(&y).unwrap().meta.image_path, abs);
}

// ---- malformed input ----------------------------------------------------------------

fn err(yaml: &str) -> MapError {
    load_with(yaml, &test_image()).expect_err("should be rejected")
}

fn assert_invalid(e: MapError, key: &str, value: &str) {
    let msg = e.to_string();
    match e {
        MapError::InvalidValue {
            key: k,
            value: v,
            file,
            ..
        } => {
            assert_eq!(k, key, "{msg}");
            assert_eq!(v, value, "{msg}");
            assert!(file.ends_with("map.yaml"), "{msg}");
            assert!(msg.contains(key) && msg.contains(value) && msg.contains("map.yaml"));
        }
        other => panic!("expected InvalidValue for {key}, got {other:?}"),
    }
}

#[test]
fn missing_image_file_names_the_path() {
    let yaml = BASE_YAML.replace("map.pgm", "nowhere.pgm");
    match err(&yaml) {
        e @ MapError::ImageNotFound { .. } => {
            let msg = e.to_string();
            assert!(
                msg.contains("nowhere.pgm") && msg.contains("map.yaml"),
                "{msg}"
            );
            if let MapError::ImageNotFound { path, .. } = e {
                assert!(path.ends_with("nowhere.pgm"));
                assert!(path.is_absolute());
            }
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn thresholds_out_of_range_or_inverted() {
    assert_invalid(
        err(&BASE_YAML.replace("occupied_thresh: 0.65", "occupied_thresh: 1.5")),
        "occupied_thresh",
        "1.5",
    );
    assert_invalid(
        err(&BASE_YAML.replace("free_thresh: 0.25", "free_thresh: -0.1")),
        "free_thresh",
        "-0.1",
    );
    let e = err(&BASE_YAML.replace("free_thresh: 0.25", "free_thresh: 0.7"));
    assert!(e.to_string().contains("occupied_thresh"), "{e}");
    assert_invalid(e, "free_thresh", "0.7");
    // equal is rejected too
    assert_invalid(
        err(&BASE_YAML.replace("free_thresh: 0.25", "free_thresh: 0.65")),
        "free_thresh",
        "0.65",
    );
    assert_invalid(
        err(&BASE_YAML.replace("free_thresh: 0.25", "free_thresh: low")),
        "free_thresh",
        "\"low\"",
    );
}

#[test]
fn bad_resolution() {
    for (v, shown) in [
        ("0", "0"),
        ("-0.05", "-0.05"),
        (".nan", "NaN"),
        (".inf", "inf"),
    ] {
        assert_invalid(
            err(&BASE_YAML.replace("resolution: 0.5", &format!("resolution: {v}"))),
            "resolution",
            shown,
        );
    }
}

#[test]
fn unknown_mode() {
    assert_invalid(
        err(&format!("{BASE_YAML}mode: fancy\n")),
        "mode",
        "\"fancy\"",
    );
    // Nav2's names are lowercase
    assert_invalid(
        err(&format!("{BASE_YAML}mode: Trinary\n")),
        "mode",
        "\"Trinary\"",
    );
}

#[test]
fn bad_origin_and_negate() {
    assert_invalid(
        err(&BASE_YAML.replace("[1.0, 2.0, 0.0]", "[1.0, 2.0]")),
        "origin",
        "[1.0, 2.0]",
    );
    assert_invalid(
        err(&BASE_YAML.replace("[1.0, 2.0, 0.0]", "[1.0, x, 0.0]")),
        "origin[1]",
        "\"x\"",
    );
    assert_invalid(
        err(&BASE_YAML.replace("negate: 0", "negate: maybe")),
        "negate",
        "\"maybe\"",
    );
}

#[test]
fn missing_keys() {
    for key in [
        "image",
        "resolution",
        "origin",
        "negate",
        "occupied_thresh",
        "free_thresh",
    ] {
        let yaml: String = BASE_YAML
            .lines()
            .filter(|l| !l.starts_with(&format!("{key}:")))
            .map(|l| format!("{l}\n"))
            .collect();
        match err(&yaml) {
            e @ MapError::MissingKey { .. } => {
                let msg = e.to_string();
                assert!(msg.contains(key) && msg.contains("map.yaml"), "{msg}");
                assert!(matches!(e, MapError::MissingKey { key: k, .. } if k == key));
            }
            other => panic!("missing {key}: {other:?}"),
        }
    }
    // `mode` is optional
    assert!(load_with(BASE_YAML, &test_image()).is_ok());
}

#[test]
fn unreadable_and_empty_images() {
    match load_with(BASE_YAML, b"this is not an image") {
        Err(e @ MapError::ImageUnreadable { .. }) => {
            assert!(e.to_string().contains("map.pgm"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    match load_with(BASE_YAML, b"") {
        Err(e @ MapError::EmptyImage { .. }) => assert!(e.to_string().contains("map.pgm"), "{e}"),
        other => panic!("{other:?}"),
    }
    // a header with zero pixels
    match load_with(BASE_YAML, b"P5\n0 0\n255\n") {
        Err(MapError::EmptyImage { .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn not_yaml_or_not_a_mapping() {
    assert!(matches!(err("image: [unclosed\n"), MapError::Yaml { .. }));
    assert!(matches!(err("- just\n- a list\n"), MapError::Yaml { .. }));
    assert!(matches!(err(""), MapError::Yaml { .. }));
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        load_map(dir.path().join("absent.yaml")),
        Err(MapError::ReadYaml { .. })
    ));
}

#[test]
fn bad_extension_keys() {
    assert_invalid(
        err(&format!("{BASE_YAML}start_pose: [1, 2]\n")),
        "start_pose",
        "[1, 2]",
    );
    assert_invalid(
        err(&format!("{BASE_YAML}landmarks:\n  door: [1, .nan]\n")),
        "landmarks.door[1]",
        "NaN",
    );
}

// ---- writer -------------------------------------------------------------------------

#[test]
fn writer_roundtrip() {
    let m = load_with(BASE_YAML, &test_image()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let extras = MapExtras {
        start_pose: Some(Pose2::new(1.5, 2.5, 0.25)),
        goal_pose: None,
        landmarks: [("door".to_string(), Pose2::new(2.0, 3.0, 0.0))].into(),
    };
    let (yaml, pgm_path) = m.grid.write_nav2(dir.path(), "copy", &extras).unwrap();
    let bytes = std::fs::read(&pgm_path).unwrap();
    assert!(bytes.starts_with(b"P5\n4 3\n255\n"));
    // trinary encoding of map_saver: occupied 0, free 254, unknown 205; top row first
    assert_eq!(&bytes[11..15], &[0, 254, 205, 0]);
    assert_eq!(&bytes[15..19], &[254, 205, 205, 254]);
    let back = World::load(&yaml).unwrap();
    assert_eq!(back.grid.cells(), m.grid.cells());
    assert_eq!(back.grid.origin(), m.grid.origin());
    assert_eq!(back.grid.resolution(), m.grid.resolution());
    assert_eq!(back.start, extras.start_pose.unwrap());
    assert_eq!(back.landmark("door"), Some(Pose2::new(2.0, 3.0, 0.0)));
    let meta = back.meta.unwrap();
    assert_eq!(meta.free_thresh, WRITE_FREE_THRESH);
    // gray 205 stays unknown with the written thresholds (it would be free with 0.25)
    assert!(1.0 - 205.0 / 255.0 >= meta.free_thresh);
}

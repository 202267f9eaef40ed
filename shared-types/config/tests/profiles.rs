//! Robot profiles as users meet them: shipped files, files on disk, bad files.

use std::path::{Path, PathBuf};

use aifnav_config::{ProfileError, RobotProfile};

fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robots")
}

#[test]
fn every_shipped_profile_loads_and_validates() {
    let names = RobotProfile::builtin_names();
    assert_eq!(
        names,
        [
            "turtlebot3_waffle",
            "turtlebot3_lds",
            "rosbot_xl",
            "turtlebot3_360"
        ]
    );
    for name in names {
        let builtin = RobotProfile::builtin(name).unwrap();
        assert_eq!(builtin.name, name);
        builtin.validate().unwrap();
        // The embedded copy is the file on disk.
        let file = shipped_dir().join(format!("{name}.toml"));
        assert_eq!(RobotProfile::load(&file).unwrap(), builtin, "{name}");
        assert_eq!(RobotProfile::resolve(name).unwrap(), builtin);
        assert_eq!(
            RobotProfile::resolve(file.to_str().unwrap()).unwrap(),
            builtin
        );
    }
    // Every .toml in the directory is a built-in.
    for entry in std::fs::read_dir(shipped_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let stem = path.file_stem().unwrap().to_str().unwrap();
            assert!(
                RobotProfile::builtin_toml(stem).is_some(),
                "{stem} not embedded"
            );
        }
    }
}

#[test]
fn shipped_profiles_match_their_robots() {
    let waffle = RobotProfile::builtin("turtlebot3_waffle").unwrap();
    assert!((waffle.model.spacing() - 2.0).abs() < 1e-12);
    assert_eq!(waffle.lidar.beams, 360);
    assert_eq!(waffle.lidar.range_max, 12.0);
    assert_eq!(waffle.base.max_linear, 0.26);
    let lds = RobotProfile::builtin("turtlebot3_lds").unwrap();
    assert_eq!(lds.lidar.range_max, 3.5);
    assert!((lds.model.spacing() - 1.0).abs() < 1e-12);
    let xl = RobotProfile::builtin("rosbot_xl").unwrap();
    assert!(xl.camera.panoramic);
    assert_eq!(xl.lidar.range_max, 18.0);
    assert_eq!(xl.base.max_linear, 0.8);
    // The real TurtleBot3 for `aifnav run`: the LDS-01 setting with a 360° camera, so the
    // gateway makes panoramas (the other TurtleBot3 profiles have none on the robot).
    let t360 = RobotProfile::builtin("turtlebot3_360").unwrap();
    assert!(t360.camera.panoramic && t360.camera.mount_yaws.is_empty());
    assert_eq!((t360.camera.width, t360.camera.height), (1920, 960));
    assert_eq!(t360.topics.camera, "/panorama/image_raw");
    assert!(!waffle.camera.panoramic && !lds.camera.panoramic);
    let mut as_lds = t360.clone();
    as_lds.name = lds.name.clone();
    as_lds.camera = lds.camera.clone();
    as_lds.topics.camera = lds.topics.camera.clone();
    assert_eq!(
        as_lds, lds,
        "turtlebot3_360 is turtlebot3_lds with a 360° camera"
    );
}

#[test]
fn profiles_round_trip_through_toml() {
    for name in RobotProfile::builtin_names() {
        let p = RobotProfile::builtin(name).unwrap();
        let text = p.to_toml_string().unwrap();
        assert_eq!(RobotProfile::from_toml_str(&text, "rt.toml").unwrap(), p);
    }
    let mut p = RobotProfile::default();
    p.model.expansion_gain = std::f64::consts::LN_2;
    p.model.on_goal_reached = aifnav_config::OnGoalReached::Explore;
    p.perception.ssim_kernel = aifnav_config::SsimKernel::Gaussian;
    p.control.backend = aifnav_config::ControlBackend::Nav2;
    p.lidar.mount_yaw = 0.1 + 0.2;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("custom.toml");
    std::fs::write(&path, p.to_toml_string().unwrap()).unwrap();
    assert_eq!(RobotProfile::load(&path).unwrap(), p);
    assert_eq!(RobotProfile::resolve(path.to_str().unwrap()).unwrap(), p);
}

fn write(dir: &Path, file: &str, text: &str) -> PathBuf {
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn unknown_key_names_the_key_and_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let base = RobotProfile::builtin_toml("turtlebot3_lds").unwrap();
    let text = base.replace("[lidar]\n", "[lidar]\nbeam_count = 720\n");
    assert_ne!(text, base);
    let path = write(dir.path(), "typo_robot.toml", &text);
    let err = RobotProfile::load(&path).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("typo_robot.toml"), "{msg}");
    assert!(msg.contains("beam_count"), "{msg}");
    assert!(msg.contains("lidar.beam_count"), "{msg}");
    let line = text.lines().position(|l| l == "beam_count = 720").unwrap() + 1;
    match err {
        ProfileError::Parse { line: l, key, .. } => {
            assert_eq!(l, Some(line));
            assert_eq!(key.as_deref(), Some("lidar.beam_count"));
        }
        other => panic!("expected a parse error, got {other:?}"),
    }

    // An unknown top-level section and an unknown key in [model] too.
    let path = write(
        dir.path(),
        "sections.toml",
        "name = \"x\"\n[lidr]\nbeams = 3\n",
    );
    let msg = RobotProfile::load(&path).unwrap_err().to_string();
    assert!(
        msg.contains("sections.toml") && msg.contains("lidr"),
        "{msg}"
    );
    let path = write(
        dir.path(),
        "model.toml",
        "name = \"x\"\n[model]\ngama = 0.9\n",
    );
    let msg = RobotProfile::load(&path).unwrap_err().to_string();
    assert!(msg.contains("model.toml") && msg.contains("gama"), "{msg}");
}

#[test]
fn out_of_range_value_names_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "bad_gamma.toml",
        "name = \"bad\"\n[model]\ngamma = 1.5\n",
    );
    let err = RobotProfile::load(&path).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("bad_gamma.toml") && msg.contains("model.gamma = 1.5"),
        "{msg}"
    );
    match err.config_error() {
        Some(aifnav_config::ConfigError::Invalid { field, .. }) => assert_eq!(field, "model.gamma"),
        None => panic!("expected an invalid value, got {err:?}"),
    }

    // TOML's nan and inf literals are caught too.
    let err = RobotProfile::from_toml_str("name = \"n\"\n[lidar]\nrange_max = nan\n", "nan.toml")
        .unwrap_err();
    assert!(err.to_string().contains("lidar.range_max = NaN"), "{err}");

    // The perception node's cache of full views on disk holds at least one.
    let err =
        RobotProfile::from_toml_str("name = \"n\"\n[perception]\nview_cache = 0\n", "cache.toml")
            .unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("perception.view_cache = 0"), "{msg}");
    match err.config_error() {
        Some(aifnav_config::ConfigError::Invalid { field, .. }) => {
            assert_eq!(field, "perception.view_cache")
        }
        None => panic!("expected an invalid value, got {err:?}"),
    }

    // The local pass compares at least one view.
    let err = RobotProfile::from_toml_str(
        "name = \"n\"\n[perception]\nlocal_match_candidates = 0\n",
        "local.toml",
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .contains("perception.local_match_candidates = 0"),
        "{err}"
    );
}

#[test]
fn wrong_type_names_the_key_and_line() {
    let err = RobotProfile::from_toml_str(
        "name = \"t\"\n\n[base]\nmax_linear = \"fast\"\n",
        "types.toml",
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("types.toml") && msg.contains("line 4") && msg.contains("base.max_linear"),
        "{msg}"
    );
    let err = RobotProfile::from_toml_str("name = \"t\"\n[base\n", "syntax.toml").unwrap_err();
    assert!(matches!(err, ProfileError::Parse { .. }), "{err}");
    assert!(err.to_string().contains("syntax.toml"), "{err}");
}

#[test]
fn missing_file_and_unknown_name() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.toml");
    let err = RobotProfile::resolve(missing.to_str().unwrap()).unwrap_err();
    assert!(matches!(err, ProfileError::Io { .. }), "{err}");
    assert!(err.to_string().contains("nope.toml"), "{err}");

    let err = RobotProfile::resolve("turtlebot9").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("turtlebot9"), "{msg}");
    for name in RobotProfile::builtin_names() {
        assert!(msg.contains(name), "{msg}");
    }
}

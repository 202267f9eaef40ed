//! The systemd units `aifnav install-units` writes: the shipped copies in
//! `configs/systemd/` are the generator's output, `systemd-analyze verify` accepts them
//! without a single warning, and `systemd-analyze security` rates each unit's exposure at
//! 4.0 or less.

use std::path::{Path, PathBuf};
use std::process::Command;

use aifnav::units::{self, Bridge, UnitPaths};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn install_into(dir: &Path, bridge: Bridge) -> Vec<PathBuf> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_aifnav"));
    cmd.args(["install-units", "--prefix"]).arg(dir).args([
        "--robot",
        "turtlebot3_waffle",
        "--ros-domain-id",
        "7",
    ]);
    if bridge == Bridge::Sim {
        cmd.arg("--sim");
    }
    let out = cmd.output().expect("aifnav runs");
    assert!(
        out.status.success(),
        "install-units failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let unit_dir = dir.join("etc/systemd/system");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&unit_dir)
        .expect("the unit folder was written")
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

fn systemd_analyze(args: &[&str], files: &[PathBuf]) -> std::process::Output {
    Command::new("systemd-analyze")
        .args(args)
        .args(files)
        .output()
        .expect("systemd-analyze is installed (Debian package systemd)")
}

/// `AIFNAV_REGENERATE=1 cargo test --release -p aifnav --test units` rewrites
/// `configs/systemd/` from the generator instead of comparing.
#[test]
fn shipped_units_are_the_generators_output() {
    let mut expected = units::units(&UnitPaths::system_default(), Bridge::Gateway);
    expected.push((
        "aifnav.env".into(),
        units::env_file("turtlebot3_waffle", "warehouse", 0),
    ));
    expected.push(("aifnav.sysusers.conf".into(), units::SYSUSERS.into()));
    if std::env::var_os("AIFNAV_REGENERATE").is_some() {
        let dir = repo().join("configs/systemd");
        std::fs::create_dir_all(&dir).unwrap();
        for (name, text) in &expected {
            std::fs::write(dir.join(name), text).unwrap();
        }
    }
    for (name, text) in expected {
        let path = repo().join("configs/systemd").join(&name);
        let shipped =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            shipped, text,
            "{name} differs from the generator's output: regenerate configs/systemd \
             (AIFNAV_REGENERATE=1)"
        );
    }
}

#[test]
fn systemd_analyze_verify_prints_nothing() {
    for bridge in [Bridge::Gateway, Bridge::Sim] {
        let dir = tempfile::tempdir().unwrap();
        let files = install_into(dir.path(), bridge);
        assert_eq!(files.len(), 6, "{files:?}");
        let out = systemd_analyze(&["verify"], &files);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        // verify exits 0 on unknown keys and only warns: any output is a failure.
        assert!(
            out.status.success() && text.trim().is_empty(),
            "systemd-analyze verify ({bridge:?}): {text}"
        );
        let env = std::fs::read_to_string(dir.path().join("etc/aifnav/aifnav.env")).unwrap();
        assert!(env.contains("ROS_DOMAIN_ID=7"), "{env}");
    }
}

#[test]
fn every_unit_is_hardened_to_exposure_4_or_less() {
    let dir = tempfile::tempdir().unwrap();
    let files = install_into(dir.path(), Bridge::Gateway);
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "service"))
    {
        let out = systemd_analyze(
            &["security", "--offline=true", "--no-pager"],
            std::slice::from_ref(f),
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let level: f64 = text
            .lines()
            .find_map(|l| l.split("exposure level for").nth(1))
            .and_then(|rest| rest.split(':').nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no exposure level for {}: {text}", f.display()));
        assert!(
            level <= 4.0,
            "{}: exposure {level} > 4.0\n{text}",
            f.display()
        );
    }
}

#[test]
fn an_unknown_robot_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["install-units", "--prefix"])
        .arg(dir.path())
        .args(["--robot", "no_such_robot"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no_such_robot"), "{err}");
    assert!(!dir.path().join("etc").exists(), "nothing may be written");
}

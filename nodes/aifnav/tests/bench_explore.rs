//! `aifnav bench explore` as a user runs it, small: mini_warehouse, one lidar profile,
//! one start, both planners, a few steps. The RESULTS.md section must have a row per
//! planner, keep what else the file holds, and name a replay command for each failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// One 6-step run of the agent in the mini warehouse from one start, quiet: `aifnav bench
/// explore --worlds mini_warehouse --robots ROBOT --planners aif --starts 1 --max-steps 6
/// --quiet ARGS… --out DIR/bench --work DIR/runs`.
fn bench_explore_mini(dir: &Path, robot: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["bench", "explore", "--worlds", "mini_warehouse", "--robots"])
        .arg(robot)
        .args([
            "--planners",
            "aif",
            "--starts",
            "1",
            "--max-steps",
            "6",
            "--quiet",
        ])
        .args(args)
        .arg("--out")
        .arg(dir.join("bench"))
        .arg("--work")
        .arg(dir.join("runs"))
        .output()
        .unwrap()
}

/// A copy of the shipped `turtlebot3_lds` profile named `name`, with `extra` appended.
fn lds_profile_copy(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robots/turtlebot3_lds.toml"),
    )
    .unwrap();
    let renamed = shipped.replace("name = \"turtlebot3_lds\"", &format!("name = \"{name}\""));
    assert_ne!(renamed, shipped);
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, renamed + extra).unwrap();
    path
}

#[test]
fn bench_explore_writes_its_section_rows_plot_and_replays() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    std::fs::create_dir_all(&out).unwrap();
    let results = out.join("RESULTS.md");
    std::fs::write(&results, "# Results\n\n## Other section\n\nkept as it is\n").unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args([
            "bench",
            "explore",
            "--worlds",
            "mini_warehouse",
            "--robots",
            "turtlebot3_lds",
            "--starts",
            "1",
            "--max-steps",
            "12",
            "--jobs",
            "2",
            "--timeout",
            "120",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .arg("--work")
        .arg(dir.path().join("runs"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stderr}\n{stdout}");
    let md = std::fs::read_to_string(&results).unwrap();
    assert!(
        md.starts_with("# Results\n\n## Other section\n\nkept as it is\n"),
        "{md}"
    );
    assert!(
        md.contains(aifnav_experiments::exploration::report::BEGIN),
        "{md}"
    );
    assert!(
        md.contains(aifnav_experiments::exploration::report::END),
        "{md}"
    );
    for planner in ["aif", "frontier"] {
        let row = md
            .lines()
            .find(|l| {
                l.starts_with(&format!(
                    "| mini_warehouse | turtlebot3_lds | {planner} | 1 |"
                ))
            })
            .unwrap_or_else(|| panic!("no {planner} row in\n{md}"));
        // 13 columns, each filled.
        let cells: Vec<&str> = row.trim_matches('|').split(" | ").collect();
        assert_eq!(cells.len(), 13, "{row}");
        assert!(cells.iter().all(|c| !c.trim().is_empty()), "{row}");
    }
    // A run below 90 % fails and is listed with its replay; one that got there is not.
    // The agent's run does not see 90 % in 12 steps (69.5 %), so the failure list is
    // exercised; the frontier explorer's row decides what to expect for it.
    for planner in ["aif", "frontier"] {
        let id = format!("mini_warehouse_turtlebot3_lds_{planner}_s1");
        let row = md
            .lines()
            .find(|l| {
                l.starts_with(&format!(
                    "| mini_warehouse | turtlebot3_lds | {planner} | 1 |"
                ))
            })
            .unwrap();
        let reached = row.trim_matches('|').split(" | ").nth(8).unwrap().trim();
        let failure = md.lines().find(|l| l.starts_with(&format!("| {id} |")));
        if planner == "aif" {
            assert_eq!(reached, "0/1", "{row}");
        }
        if reached == "1/1" {
            assert!(
                failure.is_none(),
                "a run that reached 90 % is listed as failed: {failure:?}"
            );
            continue;
        }
        let line = failure.unwrap_or_else(|| panic!("no failure line for {id} in\n{md}"));
        assert!(
            line.contains(&format!("`aifnav explore --in-process --planner {planner} --world mini_warehouse --robot turtlebot3_lds --start ")),
            "{line}"
        );
        assert!(line.contains("--max-steps 12"), "{line}");
    }
    // Each run was hosted in this process and recorded for `aifnav replay`; the
    // recording is kept for a failed run only.
    for planner in ["aif", "frontier"] {
        let rec = dir
            .path()
            .join("runs")
            .join(format!("mini_warehouse_turtlebot3_lds_{planner}_s1"))
            .join("run.mcap");
        let failed = md
            .lines()
            .any(|l| l.starts_with(&format!("| mini_warehouse_turtlebot3_lds_{planner}_s1 |")));
        assert_eq!(rec.is_file(), failed, "{planner}: recording {rec:?}");
        if planner == "aif" {
            assert!(failed, "the agent's 12-step run is below 90 %");
        }
    }
    assert!(md.contains("`aifnav explore --in-process`"), "{md}");
    let png = out.join("results").join("exploration_mini_warehouse.png");
    let img = image::open(&png).unwrap();
    assert!(img.width() >= 700 && img.height() >= 400, "{png:?}");
    let csv = std::fs::read_to_string(out.join("results").join("exploration_runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");

    // Running again, as processes, rewrites the section in place (one section, the rest
    // kept).
    let again = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args(["bench", "explore", "--worlds", "mini_warehouse", "--robots"])
        .args(["turtlebot3_lds", "--planners", "frontier", "--starts", "1"])
        .args(["--max-steps", "5", "--processes", "--quiet", "--out"])
        .arg(&out)
        .arg("--work")
        .arg(dir.path().join("runs"))
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let md2 = std::fs::read_to_string(&results).unwrap();
    assert_eq!(
        md2.matches(aifnav_experiments::exploration::report::BEGIN)
            .count(),
        1
    );
    assert!(md2.starts_with("# Results\n\n## Other section\n\nkept as it is\n"));
    assert!(
        !md2.contains("| mini_warehouse | turtlebot3_lds | aif |"),
        "{md2}"
    );
    assert!(md2.contains("planner and control as processes"), "{md2}");
    let rec = dir
        .path()
        .join("runs")
        .join("mini_warehouse_turtlebot3_lds_frontier_s1")
        .join("run.mcap");
    assert!(!rec.exists(), "a run as processes records nothing: {rec:?}");
}

/// A robot profile given as a file, whose `name` is no built-in profile's, is measured
/// like a built-in one: the benchmark reads the file it was given, not the name the run's
/// summary holds (every such run failed with "unknown robot profile" before).
#[test]
fn bench_explore_measures_a_robot_profile_given_as_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let profile = lds_profile_copy(dir.path(), "lds_copy", "");
    let out = dir.path().join("bench");
    let run = bench_explore_mini(dir.path(), &profile, &[]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    let csv = std::fs::read_to_string(out.join("results").join("exploration_runs.csv")).unwrap();
    let row = csv
        .lines()
        .find(|l| l.starts_with("mini_warehouse_lds_copy_aif_s1,"))
        .unwrap_or_else(|| panic!("no row of the profile's run: {csv}"));
    assert!(!row.contains("did not finish"), "{row}");
    assert!(row.contains(",lds_copy,aif,"), "{row}");
}

#[test]
fn bench_explore_refuses_bad_inputs_before_running() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--worlds", "atlantis"], "atlantis"),
        (vec!["--robots", "r2d2"], "r2d2"),
        (vec!["--starts", "0"], "--starts"),
        (vec!["--max-distance=-3"], "--max-distance"),
        (
            vec!["--map", "/nonexistent/map.yaml"],
            "/nonexistent/map.yaml",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
            .args(["bench", "explore", "--quiet", "--out"])
            .arg(dir.path())
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            !dir.path().join("RESULTS.md").exists(),
            "{args:?} wrote results"
        );
    }
}

/// `--no-record` records no run, not even a failed one (whose recording the benchmark
/// otherwise keeps), and the section says so; and a profile that turns the seen floor on
/// (`[model.seen_floor]`) runs through the benchmark like any other.
#[test]
fn bench_explore_without_recordings_and_with_the_seen_floor_on() {
    let dir = tempfile::tempdir().unwrap();
    let profile = lds_profile_copy(
        dir.path(),
        "lds_seen",
        "\n[model.seen_floor]\nenabled = true\n",
    );
    let out = dir.path().join("bench");
    let run = bench_explore_mini(dir.path(), &profile, &["--no-record"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let md = std::fs::read_to_string(out.join("RESULTS.md")).unwrap();
    assert!(
        md.contains("| mini_warehouse_lds_seen_aif_s1 |"),
        "the 6-step run is below 90 % and listed as failed:\n{md}"
    );
    assert!(md.contains("--in-process --no-record`"), "{md}");
    assert!(md.contains("this benchmark recorded no run"), "{md}");
    let run_dir = dir
        .path()
        .join("runs")
        .join("mini_warehouse_lds_seen_aif_s1");
    assert!(run_dir.join("summary.json").is_file());
    assert!(
        !run_dir.join("run.mcap").exists(),
        "a recording was written"
    );
    // The model the run left holds the seen floor's setting.
    let node =
        aifnav_inference::InferenceNode::load_checkpoint(&run_dir.join("model.ckpt")).unwrap();
    assert!(node.model().params().seen_floor.enabled);
}

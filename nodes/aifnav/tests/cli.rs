//! The `aifnav` command as a user runs it (this also makes `cargo test` build the binary,
//! which the stack tests in `tests/` launch).

use std::process::Command;

fn aifnav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aifnav"))
}

#[test]
fn tolman_json_on_a_custom_layout() {
    let dir = tempfile::tempdir().unwrap();
    let maze = dir.path().join("small.txt");
    // A small maze in the same format: route 1 short, route 2 long.
    std::fs::write(&maze, "#####\n#2G1#\n#2#A#\n#2S.#\n#####\n").unwrap();
    let out = aifnav()
        .args([
            "experiment",
            "tolman",
            "--agents",
            "2",
            "--runs",
            "2",
            "--json",
            "--maze",
        ])
        .arg(&maze)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for cond in ["none", "block_a", "block_b"] {
        let c = &v["conditions"][cond];
        let total: u64 = ["route1", "route2", "route3", "failed"]
            .iter()
            .map(|k| {
                c[k].as_u64()
                    .unwrap_or_else(|| panic!("{cond}.{k} missing"))
            })
            .sum();
        assert_eq!(total, 4, "{cond}: 2 agents x 2 runs");
    }
}

#[test]
fn node_gateway_is_the_gateway_node() {
    // Refused before anything touches the network: the DDS domain is checked first.
    let out = aifnav()
        .args(["node", "gateway", "--ros-domain-id", "500"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ROS_DOMAIN_ID = \"500\": must be between 0 and 232"),
        "{err}"
    );
    let out = aifnav().args(["node", "nope"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("gateway"));
}

#[test]
fn bad_arguments_get_clear_errors() {
    let out = aifnav()
        .args(["experiment", "tolman", "--maze", "/nonexistent/maze.txt"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/maze.txt"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let maze = dir.path().join("bad.txt");
    std::fs::write(&maze, "#G#\n#x#\n#S#\n").unwrap();
    let out = aifnav()
        .args(["experiment", "tolman", "--maze"])
        .arg(&maze)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 2, column 2"), "{err}");

    let out = aifnav().args(["explore", "--start", "1"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("x,y[,yaw]"));

    // A start with a leading minus is a value, not an unknown flag; outside the house it
    // is refused at once, naming the pose and the nearest free one, and no node runs.
    let dir = tempfile::tempdir().unwrap();
    let out = aifnav()
        .args([
            "explore",
            "--world",
            "house",
            "--quiet",
            "--start",
            "-7.7,-2.8",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("start pose (-7.70, -2.80) is outside the map")
            && err.contains("nearest free pose is 0.2"),
        "{err}"
    );
    assert!(
        !dir.path().join("logs/sim.log").exists(),
        "a node was started"
    );
    // Inside a wall (the house's wall at y = 4.0..4.15): refused the same way.
    let out = aifnav()
        .args([
            "explore",
            "--world",
            "house",
            "--quiet",
            "--start",
            "5.0,4.07,1.57",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("start pose (5.00, 4.07) is not free") && err.contains("nearest free pose"),
        "{err}"
    );

    let out = aifnav()
        .args(["explore", "--world", "atlantis"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("atlantis"), "{err}");
}

#[test]
fn bench_step_prints_its_figures() {
    let out = aifnav()
        .args([
            "bench",
            "step",
            "--states",
            "200",
            "--iterations",
            "5",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let states = v["states"].as_u64().unwrap();
    assert!((180..=220).contains(&states), "{states}");
    assert!(v["median_us"].as_f64().unwrap() > 0.0);
    assert!(v["p99_us"].as_f64().unwrap() >= v["median_us"].as_f64().unwrap());
    assert!(v["bytes_per_state"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_scale_prints_one_json_line_per_case() {
    let dir = tempfile::tempdir().unwrap();
    let out = aifnav()
        .args([
            "bench",
            "scale",
            "--states",
            "200",
            "--iterations",
            "3",
            "--json",
            "--quiet",
            "--dir",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let cases: Vec<&str> = lines.iter().map(|v| v["case"].as_str().unwrap()).collect();
    assert_eq!(
        cases,
        ["arrival", "new_place", "lost", "goal", "compaction"]
    );
    for v in &lines {
        for k in ["states", "views", "samples", "as_expected"] {
            assert!(v[k].as_u64().is_some_and(|n| n > 0), "{k} in {v}");
        }
        let (m, p, x) = (
            v["median_us"].as_f64().unwrap(),
            v["p99_us"].as_f64().unwrap(),
            v["max_us"].as_f64().unwrap(),
        );
        assert!(0.0 < m && m <= p && p <= x, "{v}");
        assert!(v["rss_bytes_per_state"].as_f64().is_some(), "{v}");
        assert!(v["rss_bytes_per_view"].as_f64().is_some(), "{v}");
        // Every sample did what its case says (a new view stored, relocalised, ...).
        assert_eq!(v["as_expected"], v["samples"], "{v}");
    }
    // Three runs, two steps each while kidnapped.
    assert_eq!(lines[2]["samples"], 6);
    // The compaction's child wrote its checkpoints and said what it took.
    let c = &lines[4];
    assert!(c["background_median_us"].as_f64().unwrap() > 0.0, "{c}");
    assert!(
        c["child_peak_bytes_per_state"].as_f64().unwrap() > 0.0,
        "{c}"
    );
    // The journals were written in --dir.
    assert!(dir.path().join("views.journal").metadata().unwrap().len() > 16 * 1024);
    assert!(dir.path().join("model.ckpt").exists());
}

#[test]
fn world_generate_writes_a_map_explore_takes_and_refuses_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let yaml = dir.path().join("wh.yaml");
    let out = aifnav()
        .args([
            "world",
            "generate",
            "warehouse",
            "--size",
            "40x30",
            "--seed",
            "3",
        ])
        .arg("--out")
        .arg(&yaml)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("wh.pgm").exists());
    let world = aifnav_sim::World::resolve(yaml.to_str().unwrap()).unwrap();
    // 40 × 30 m of floor plus 0.4 m of wall and margin each side, 0.05 m cells.
    assert_eq!((world.grid.width(), world.grid.height()), (816, 616));
    let refused = |size: &str, out: &str, message: &str| {
        let o = aifnav()
            .args(["world", "generate", "warehouse", "--size", size, "--out"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(message),
            "{size} {out}: {err}"
        );
    };
    refused("10x30", "a.yaml", "each side must be between 20 and 200 m");
    refused("40", "a.yaml", "expected WIDTHxDEPTH in metres");
    refused("40xfar", "a.yaml", "\"far\" is not a number of metres");
    refused("40x30", "a.png", "must name the map's YAML file");
    assert!(
        !dir.path().join("a.pgm").exists(),
        "nothing written when refused"
    );
}

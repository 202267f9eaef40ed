//! `aifnav bench dds` on a tiny sample count: it runs (in a network namespace it makes
//! itself, so it needs root like the gateway's DDS tests), prints well-formed figures for
//! every path and payload, under the default scheduling and again under SCHED_FIFO
//! (`--sched-fifo`), and rewrites its section of a results file, keeping the rest. No
//! timing is asserted.

use std::process::Command;

#[test]
fn bench_dds_runs_and_writes_its_section() {
    let dir = tempfile::tempdir().expect("tempdir");
    let results = dir.path().join("RESULTS.md");
    std::fs::write(
        &results,
        "# Results\n\nkept above\n\n## Other\nkept below\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aifnav"))
        .args([
            "bench",
            "dds",
            "--samples",
            "20",
            "--warmup",
            "5",
            "--rate",
            "100",
            "--json",
            "--quiet",
            "--sched-fifo",
            "10",
            "--results",
        ])
        .arg(&results)
        .output()
        .expect("run aifnav bench dds");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "aifnav bench dds failed ({}; it needs CAP_SYS_ADMIN for its network namespace):\n{stdout}\n{stderr}",
        out.status
    );
    let runs: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(runs.len(), 2, "a run per scheduling: {stdout}");
    assert_eq!(runs[0]["scheduling"], "default");
    assert_eq!(runs[1]["scheduling"], serde_json::json!({"fifo": 10}));
    check_run(&runs[0], true);
    check_run(&runs[1], false);
    let md = std::fs::read_to_string(&results).unwrap();
    assert!(md.starts_with("# Results\n\nkept above\n"), "{md}");
    assert!(md.contains("## Other\nkept below\n"), "{md}");
    assert!(md.contains("<!-- BEGIN dds-latency"), "{md}");
    assert!(md.contains("<!-- END dds-latency -->"), "{md}");
    assert!(md.contains("aifnav bench dds --samples 20"), "{md}");
    assert!(md.contains("### Threads under SCHED_OTHER"), "{md}");
    assert!(
        md.contains("### Threads under SCHED_FIFO priority 10"),
        "{md}"
    );
    assert_eq!(
        md.matches("| path | payload | p50 | p99 | max | received / sent |")
            .count(),
        2,
        "{md}"
    );
    // The spinning rows in the run under the default scheduling only.
    assert_eq!(md.matches("| iceoryx2 (the stack's").count(), 7, "{md}");
    assert_eq!(md.matches("subscriber spinning |").count(), 4, "{md}");
}

/// One run's figures: every path and payload, each sample sent received or lost.
fn check_run(r: &serde_json::Value, spinning: bool) {
    assert_eq!(r["samples"], 20);
    let series = r["series"].as_array().expect("series");
    let mut seen = Vec::new();
    for s in series {
        let (path, payload) = (s["path"].as_str().unwrap(), s["payload"].as_str().unwrap());
        seen.push(format!("{path}/{payload}"));
        let sent = s["sent"].as_u64().unwrap();
        let lost = s["lost"].as_u64().unwrap();
        let l = &s["latency"];
        let n = l["samples"].as_u64().unwrap();
        assert_eq!(sent, 20, "{s}");
        assert_eq!(n + lost, sent, "{s}");
        assert!(s["bytes"].as_u64().unwrap() > 0, "{s}");
        if n > 0 {
            let (p50, p99, max) = (
                l["p50_ms"].as_f64().unwrap(),
                l["p99_ms"].as_f64().unwrap(),
                l["max_ms"].as_f64().unwrap(),
            );
            assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{s}");
        }
        if path.starts_with("iceoryx2") {
            // Shared memory loses nothing.
            assert_eq!(lost, 0, "{s}");
        }
    }
    let want: Vec<String> = ["iceoryx2", "dds", "gateway", "gateway_added"]
        .iter()
        .flat_map(|p| ["scan", "image"].map(|x| format!("{p}/{x}")))
        .chain(["iceoryx2_in_place/image".to_string()])
        .chain(
            [
                "iceoryx2_spin/scan",
                "iceoryx2_in_place_spin/image",
                "dds_spin/scan",
                "dds_spin/image",
            ]
            .into_iter()
            .filter(|_| spinning)
            .map(String::from),
        )
        .collect();
    for key in ["image_spin_ratio_p50", "scan_spin_ratio_p99"] {
        assert_eq!(r[key].is_number(), spinning, "{key}: {}", r[key]);
    }
    let mut sorted = seen.clone();
    sorted.sort();
    let mut want_sorted = want.clone();
    want_sorted.sort();
    assert_eq!(sorted, want_sorted);
}

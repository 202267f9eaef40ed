//! Timing probe (not a benchmark): `cargo test -p aifnav-sim --release --test timing --
//! --ignored --nocapture`.

use aifnav_sim::{BoxObstacle, CmdVel, Event, Panorama, Pose2, Scan, SimParams, Simulator, World};
use std::time::Instant;

fn time<F: FnMut()>(n: usize, mut f: F) -> (f64, f64) {
    f();
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    (v[n / 2], v[n * 99 / 100])
}

#[test]
#[ignore = "timing probe; run with --ignored --nocapture"]
fn timing_report() {
    for name in ["warehouse", "house", "tolman"] {
        let t = Instant::now();
        let w = World::builtin(name).unwrap();
        let load = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let mut sim = Simulator::new(w, SimParams::default(), 1).unwrap();
        let init = t.elapsed().as_secs_f64() * 1e3;
        sim.apply(&Event::AddBox {
            id: "a".into(),
            obstacle: BoxObstacle::new(7.0, 2.6, 0.3, 0.8, 0.6),
        })
        .unwrap();
        sim.apply(&Event::AddBox {
            id: "b".into(),
            obstacle: BoxObstacle::new(3.0, 2.4, 0.0, 0.6, 0.6),
        })
        .unwrap();
        let mut scan = Scan::default();
        let (s50, s99) = time(2000, || sim.scan_into(&mut scan));
        let noiseless = time(2000, || {
            std::hint::black_box(sim.scan_noiseless());
        });
        let mut pano = Panorama::default();
        let (p50, p99) = time(1000, || sim.panorama_into(&mut pano));
        let mut k = 0u64;
        let (st50, st99) = time(5000, || {
            k += 1;
            sim.step_once(CmdVel::new(0.3, if k % 400 < 200 { 0.4 } else { -0.4 }));
        });
        let big = {
            let mut p = SimParams::default();
            p.panorama.width = 1024;
            p.panorama.height = 256;
            let s = Simulator::new(World::builtin(name).unwrap(), p, 1).unwrap();
            let mut pano = Panorama::default();
            time(200, || s.panorama_into(&mut pano))
        };
        let _ = Pose2::default();
        println!(
            "{name:>10}: load {load:.1} ms, Simulator::new {init:.1} ms | 360-beam 12 m scan \
             (noise + coverage) median {s50:.0} µs p99 {s99:.0} µs, noiseless median {:.0} µs | \
             panorama 256x64 median {p50:.0} µs p99 {p99:.0} µs, 1024x256 median {:.0} µs | \
             physics step median {st50:.1} µs p99 {st99:.1} µs",
            noiseless.0, big.0
        );
    }
}

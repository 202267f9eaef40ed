//! A closed loop of the explorer core alone on a true map: a point robot teleported to
//! each waypoint when the straight segment there is collision-free on the true map (a
//! disc of the robot's radius), scanned with the simulator's lidar along the way, with
//! coverage measured as the simulator measures it (reachable floor crossed by a beam).

#![allow(dead_code)] // each test binary uses a part

use std::collections::VecDeque;

use aifnav_config::RobotProfile;
use aifnav_frontier::core::{
    Cell, Decision, Explorer, FrontierCounts, FrontierParams, MotionReport, Pose, RobotGeometry,
    ScanView, SwitchReason,
};
use aifnav_sim::core::coverage::cspace;
use aifnav_sim::{Coverage, Lidar, OccupancyGrid, Pose2, Scan, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Spacing of the scans taken along a segment, metres (the stack scans at 5 Hz while
/// driving at 0.26 m/s: every 5 cm; this is coarser, and so harder on the explorer).
pub const SCAN_SPACING: f64 = 0.5;

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub world: String,
    pub profile: String,
    pub steps: u64,
    pub complete: bool,
    pub final_counts: FrontierCounts,
    pub distance: f64,
    /// Distance driven when 80 / 90 / 95 % of the reachable floor had been seen.
    pub d80: Option<f64>,
    pub d90: Option<f64>,
    pub d95: Option<f64>,
    pub coverage: f64,
    pub reachable_m2: f64,
    /// Waypoint segments that would have crossed a wall (the robot stayed).
    pub blocked_segments: u32,
    /// Motions stopped by a phantom obstacle.
    pub phantom_blocks: u32,
    /// Commitments that returned to the target committed two commitments before.
    pub alternations: u32,
    pub commitments: u32,
    pub better_switches: u64,
    pub set_aside: u64,
    pub retries: u64,
    /// Area of the largest 8-connected blob of reachable floor still unknown to the
    /// explorer at the end, m².
    pub largest_unknown_blob_m2: f64,
    /// Reachable floor unknown to the explorer at the end, m².
    pub unknown_reachable_m2: f64,
}

impl RunResult {
    pub fn line(&self) -> String {
        let f = |d: Option<f64>| d.map_or("-".to_string(), |d| format!("{d:.1} m"));
        format!(
            "{:<15} {:<18} steps {:>4} {:<9} dist {:>6.1} m  d80 {:>8}  d90 {:>8}  d95 {:>8}  coverage {:>5.1} % of {:>6.1} m²  commitments {:>3}  better {:>2}  alternations {}  set aside {:>2}  unknown reachable {:.2} m² (largest blob {:.2} m²)  final {:?}",
            self.world,
            self.profile,
            self.steps,
            if self.complete { "complete" } else { "LIMIT" },
            self.distance,
            f(self.d80),
            f(self.d90),
            f(self.d95),
            100.0 * self.coverage,
            self.reachable_m2,
            self.commitments,
            self.better_switches,
            self.alternations,
            self.set_aside,
            self.unknown_reachable_m2,
            self.largest_unknown_blob_m2,
            self.final_counts,
        )
    }
}

/// The lidar of a profile, in the simulator (beams at the base centre, as the simulator
/// has them: `mount_x` is not simulated).
pub fn lidar(profile: &RobotProfile) -> Lidar {
    Lidar::new(profile.lidar.clone()).expect("valid lidar")
}

/// The robot geometry the explorer gets: the profile's, with the lidar at the base centre
/// like the simulator's.
pub fn geometry(profile: &RobotProfile) -> RobotGeometry {
    RobotGeometry {
        lidar_x: 0.0,
        ..RobotGeometry::from_profile(profile)
    }
}

/// Whether the straight segment between two map-frame points keeps the robot's disc on
/// the true map's configuration space.
pub fn segment_free(grid: &OccupancyGrid, cs: &[bool], a: (f64, f64), b: (f64, f64)) -> bool {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = (len / (0.25 * grid.resolution())).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        grid.world_to_cell(x, y)
            .is_some_and(|(ix, iy)| cs[grid.index(ix, iy)])
    })
}

/// An axis-aligned rectangle in the map frame `(x0, y0, x1, y1)` that stops the robot but
/// that the lidar does not see (glass, a step down).
pub type Phantom = (f64, f64, f64, f64);

fn crosses(p: &Phantom, a: (f64, f64), b: (f64, f64)) -> bool {
    let n = 200;
    (0..=n).any(|k| {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        x >= p.0 && x <= p.2 && y >= p.1 && y <= p.3
    })
}

/// Runs the explorer on `world` from its start pose until it reports complete or
/// `max_steps` pass.
pub fn run(
    world: &World,
    profile_name: &str,
    params: FrontierParams,
    max_steps: u64,
    seed: u64,
) -> RunResult {
    run_with(world, profile_name, params, max_steps, seed, &[])
}

/// [`run`] with phantom obstacles: a waypoint segment crossing one is reported blocked.
pub fn run_with(
    world: &World,
    profile_name: &str,
    params: FrontierParams,
    max_steps: u64,
    seed: u64,
    phantoms: &[Phantom],
) -> RunResult {
    let profile = RobotProfile::builtin(profile_name).expect("profile");
    let robot = geometry(&profile);
    let lidar = lidar(&profile);
    let grid = &world.grid;
    let radius = profile.base.radius;
    let cs = cspace(grid, radius);
    let mut coverage = Coverage::new(grid, world.start.x, world.start.y, radius);
    let mut explorer = Explorer::new(params.clone(), robot).expect("explorer");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = world.start;
    let mut truth = start;
    let mut scan = Scan::default();
    let mut sense = |truth: &Pose2, explorer: &mut Explorer, coverage: &mut Coverage| {
        lidar.scan_into(
            grid,
            &[],
            truth,
            Some(&mut rng),
            |i| coverage.mark(i),
            &mut scan,
        );
        let odom = start.between(truth);
        let view = ScanView {
            ranges: &scan.ranges,
            angle_min: 0.0, // the simulator's message frame: beam 0 along the sensor axis
            angle_increment: f64::from(scan.angle_increment),
            range_min: f64::from(scan.range_min),
            range_max: f64::from(scan.range_max),
        };
        explorer
            .integrate_scan(&view, Pose::new(odom.x, odom.y, odom.yaw))
            .expect("scan integrates");
    };
    sense(&truth, &mut explorer, &mut coverage);
    let reachable_m2 = coverage.stats().reachable_m2;
    let mut result = RunResult {
        world: world.name.clone(),
        profile: profile_name.to_string(),
        steps: 0,
        complete: false,
        final_counts: FrontierCounts::default(),
        distance: 0.0,
        d80: None,
        d90: None,
        d95: None,
        coverage: 0.0,
        reachable_m2,
        blocked_segments: 0,
        phantom_blocks: 0,
        alternations: 0,
        commitments: 0,
        better_switches: 0,
        set_aside: 0,
        retries: 0,
        largest_unknown_blob_m2: 0.0,
        unknown_reachable_m2: 0.0,
    };
    let note = |distance: f64, coverage: &Coverage, r: &mut RunResult| {
        let c = coverage.stats().fraction();
        for (level, slot) in [(0.8, &mut r.d80), (0.9, &mut r.d90), (0.95, &mut r.d95)] {
            if c >= level && slot.is_none() {
                *slot = Some(distance);
            }
        }
    };
    note(0.0, &coverage, &mut result);
    let trace = std::env::var_os("FRONTIER_TRACE").is_some();
    let mut motion = None;
    let mut targets: Vec<(f64, f64)> = Vec::new();
    let mut last_id = 0;
    for _ in 0..max_steps {
        let odom = start.between(&truth);
        let report = explorer
            .step(Pose::new(odom.x, odom.y, odom.yaw), motion)
            .expect("step");
        result.steps = report.step;
        result.final_counts = report.counts;
        if trace {
            let m = match report.decision {
                Decision::Move(mv) => {
                    let t = start.transform_point(mv.target.0, mv.target.1);
                    format!(
                        "target {} at ({:.2}, {:.2}) cost {:.1}",
                        mv.target_id, t.0, t.1, mv.cost
                    )
                }
                d => format!("{d:?}"),
            };
            println!(
                "  step {:>4} dist {:>6.1} cov {:>5.1} % {m} switch {:?} {:?}",
                report.step,
                result.distance,
                100.0 * coverage.stats().fraction(),
                report.switch,
                report.counts
            );
        }
        match report.decision {
            Decision::Complete => {
                result.complete = true;
                break;
            }
            Decision::Wait(w) => panic!("explorer waits ({w:?}) with a map"),
            Decision::Move(mv) => {
                if mv.target_id != last_id {
                    last_id = mv.target_id;
                    let t = mv.target;
                    if targets.len() >= 2 {
                        let back = targets[targets.len() - 2];
                        if (back.0 - t.0).hypot(back.1 - t.1) <= params.match_radius
                            && report.switch == Some(SwitchReason::Better)
                        {
                            result.alternations += 1;
                        }
                    }
                    targets.push(t);
                }
                let (wx, wy) = start.transform_point(mv.waypoint.0, mv.waypoint.1);
                let a = (truth.x, truth.y);
                if !segment_free(grid, &cs, a, (wx, wy)) {
                    result.blocked_segments += 1;
                    motion = Some(MotionReport::Blocked);
                    continue;
                }
                if phantoms.iter().any(|p| crosses(p, a, (wx, wy))) {
                    result.phantom_blocks += 1;
                    motion = Some(MotionReport::Blocked);
                    continue;
                }
                let yaw = aifnav_sim::wrap_angle(start.yaw + mv.yaw);
                let len = (wx - a.0).hypot(wy - a.1);
                let n = (len / SCAN_SPACING).ceil().max(1.0) as usize;
                for k in 1..=n {
                    let t = k as f64 / n as f64;
                    truth = Pose2::new(a.0 + t * (wx - a.0), a.1 + t * (wy - a.1), yaw);
                    sense(&truth, &mut explorer, &mut coverage);
                    note(result.distance + t * len, &coverage, &mut result);
                }
                result.distance += len;
                motion = Some(MotionReport::Reached);
            }
        }
    }
    let stats = explorer.stats();
    result.commitments = targets.len() as u32;
    result.better_switches = stats.switches_better;
    result.set_aside = stats.set_aside;
    result.retries = stats.retries;
    result.coverage = coverage.stats().fraction();
    let (unknown, blob) = unknown_reachable(world, &coverage, &explorer);
    result.unknown_reachable_m2 = unknown;
    result.largest_unknown_blob_m2 = blob;
    result
}

/// Reachable floor the explorer's grid still has as unknown, and its largest 8-connected
/// blob, m².
fn unknown_reachable(world: &World, coverage: &Coverage, explorer: &Explorer) -> (f64, f64) {
    let grid = &world.grid;
    let (w, h) = (grid.width(), grid.height());
    let reach = coverage.reachable_mask();
    let unknown: Vec<bool> = (0..w * h)
        .map(|i| {
            if !reach[i] {
                return false;
            }
            let (ix, iy) = (i % w, i / w);
            let (x, y) = grid.cell_center(ix, iy);
            let (ox, oy) = world.start.inverse_transform_point(x, y);
            explorer.grid().cell_at_point(ox, oy) == Cell::Unknown
        })
        .collect();
    let area = grid.cell_area();
    let total = unknown.iter().filter(|&&u| u).count() as f64 * area;
    let mut seen = vec![false; w * h];
    let mut largest = 0usize;
    for s in 0..w * h {
        if !unknown[s] || seen[s] {
            continue;
        }
        seen[s] = true;
        let mut q = VecDeque::from([s]);
        let mut n = 0;
        while let Some(i) = q.pop_front() {
            n += 1;
            let (ix, iy) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (ix + dx, iy + dy);
                    if grid.in_bounds(nx, ny) {
                        let j = grid.index(nx as usize, ny as usize);
                        if unknown[j] && !seen[j] {
                            seen[j] = true;
                            q.push_back(j);
                        }
                    }
                }
            }
        }
        largest = largest.max(n);
    }
    (total, largest as f64 * area)
}

//! The `--out DIR` files: `trajectory.csv`, `coverage.csv` and, on exit,
//! `sim_summary.json`.
//!
//! - `trajectory.csv`, header `t,x,y,yaw`: simulated time (s) and the ground-truth pose in
//!   the map frame (m, rad), at least 10 rows per simulated second (one per control tick,
//!   or one per physics step when ticks are slower than 10 Hz), starting at `t = 0`.
//! - `coverage.csv`, header `distance_m,covered_m2`: distance driven and lidar-covered
//!   reachable floor, one row per control tick on which either changed.
//! - `sim_summary.json`: see [`Summary`]; written atomically (temporary file + rename).
//!
//! The CSV files are buffered and flushed at least once a second of wall clock and on exit.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::core::geom::Pose2;

pub const TRAJECTORY_FILE: &str = "trajectory.csv";
pub const COVERAGE_FILE: &str = "coverage.csv";
pub const SUMMARY_FILE: &str = "sim_summary.json";
pub const TRAJECTORY_HEADER: &str = "t,x,y,yaw";
pub const COVERAGE_HEADER: &str = "distance_m,covered_m2";

/// Longest time between flushes of the CSV files, wall clock.
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// The run's totals, written as `sim_summary.json` on exit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Simulated time at exit, seconds.
    pub sim_time_s: f64,
    /// Ground-truth distance driven, metres.
    pub distance_m: f64,
    /// Reachable floor seen by the lidar, m².
    pub covered_m2: f64,
    /// All floor reachable from the start, m².
    pub reachable_m2: f64,
    /// `covered_m2 / reachable_m2`.
    pub coverage: f64,
    /// Collision episodes.
    pub collisions: u64,
    /// Panoramas captured.
    pub captures: u64,
    /// World name.
    pub world: String,
    /// Robot profile name.
    pub robot: String,
    /// Start pose in the map frame `[x, y, yaw]`.
    pub start: [f64; 3],
    /// Pose of the odometry frame's origin in the map frame `[x, y, yaw]` (to draw the
    /// agent's odometry-frame map over the occupancy map).
    pub odom_origin: [f64; 3],
    /// Control ticks integrated.
    pub ticks: u64,
    /// `lockstep` or `realtime`.
    pub mode: String,
    pub seed: u64,
    /// `CmdVel`s rejected by validation (treated as stop).
    pub rejected_cmd_vel: u64,
    /// Why the run ended: a stop rule (`max_steps`, `max_distance`, `coverage`),
    /// `max_sim_time`, `signal` or `requested`; empty if it did not end cleanly.
    pub stop_reason: String,
    /// Raw odometry against the ground truth (the odometry frame placed at the start
    /// pose, map frame): position error at the last tick, metres. A teleport counts.
    pub odometry_error_end_m: f64,
    /// The largest position error over the run's ticks, metres.
    pub odometry_error_max_m: f64,
    /// The scenario events that fired, in order.
    pub events: Vec<FiredEvent>,
}

/// A scenario event that fired (`sim_summary.json`'s `events`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FiredEvent {
    /// Simulated time, seconds.
    pub time: f64,
    /// Physics step.
    pub step: u64,
    /// The event, as the scenario file writes it.
    pub event: crate::core::Event,
    /// Why the simulator refused it, if it did (`null`: applied).
    pub error: Option<String>,
}

/// A writer that counts the bytes it was given.
struct Counted<W> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

type CsvWriter = BufWriter<Counted<File>>;

/// Where a CSV file is: its length in bytes and its rows (header not counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, Serialize)]
pub struct CsvPosition {
    pub bytes: u64,
    pub rows: u64,
}

/// The open output files.
pub struct OutputFiles {
    dir: PathBuf,
    trajectory: CsvWriter,
    coverage: CsvWriter,
    last_flush: Instant,
    trajectory_rows: u64,
    coverage_rows: u64,
}

impl OutputFiles {
    /// Creates `dir` if needed and the two CSV files with their headers (truncating old
    /// ones).
    pub fn create(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let open = |name: &str, header: &str| -> io::Result<CsvWriter> {
            let file = Counted {
                inner: File::create(dir.join(name))?,
                bytes: 0,
            };
            let mut w = BufWriter::with_capacity(64 << 10, file);
            writeln!(w, "{header}")?;
            w.flush()?;
            Ok(w)
        };
        Ok(Self {
            trajectory: open(TRAJECTORY_FILE, TRAJECTORY_HEADER)?,
            coverage: open(COVERAGE_FILE, COVERAGE_HEADER)?,
            dir: dir.to_owned(),
            last_flush: Instant::now(),
            trajectory_rows: 0,
            coverage_rows: 0,
        })
    }

    /// Opens the CSV files of a run to go on at `trajectory` and `coverage` (a resume
    /// point's positions): each is cut to that length and written after it. A file shorter
    /// than its position, or whose header is not this version's, is refused (the resume
    /// point does not belong to it).
    pub fn resume(dir: &Path, trajectory: CsvPosition, coverage: CsvPosition) -> io::Result<Self> {
        let open = |name: &str, header: &str, at: CsvPosition| -> io::Result<CsvWriter> {
            let path = dir.join(name);
            let mut f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(&path)
                .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
            let len = f.metadata()?.len();
            if len < at.bytes {
                return Err(io::Error::other(format!(
                    "{} is {len} bytes, shorter than the {} the resume point needs",
                    path.display(),
                    at.bytes
                )));
            }
            let mut head = vec![0u8; header.len() + 1];
            io::Read::read_exact(&mut f, &mut head).map_err(|e| {
                io::Error::new(e.kind(), format!("{}: no header: {e}", path.display()))
            })?;
            if head[..header.len()] != *header.as_bytes() || head[header.len()] != b'\n' {
                return Err(io::Error::other(format!(
                    "{}: the header is not `{header}`",
                    path.display()
                )));
            }
            f.set_len(at.bytes)?;
            io::Seek::seek(&mut f, io::SeekFrom::Start(at.bytes))?;
            let file = Counted {
                inner: f,
                bytes: at.bytes,
            };
            Ok(BufWriter::with_capacity(64 << 10, file))
        };
        Ok(Self {
            trajectory: open(TRAJECTORY_FILE, TRAJECTORY_HEADER, trajectory)?,
            coverage: open(COVERAGE_FILE, COVERAGE_HEADER, coverage)?,
            dir: dir.to_owned(),
            last_flush: Instant::now(),
            trajectory_rows: trajectory.rows,
            coverage_rows: coverage.rows,
        })
    }

    /// Where the two CSV files are (trajectory, coverage), buffered rows included.
    pub fn positions(&self) -> (CsvPosition, CsvPosition) {
        let at = |w: &CsvWriter, rows| CsvPosition {
            bytes: w.get_ref().bytes + w.buffer().len() as u64,
            rows,
        };
        (
            at(&self.trajectory, self.trajectory_rows),
            at(&self.coverage, self.coverage_rows),
        )
    }

    /// Flushes both CSV files and makes them durable (`fdatasync`).
    pub fn sync(&mut self) -> io::Result<()> {
        self.flush()?;
        self.trajectory.get_ref().inner.sync_data()?;
        self.coverage.get_ref().inner.sync_data()
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// One ground-truth sample.
    pub fn trajectory(&mut self, t: f64, pose: &Pose2) -> io::Result<()> {
        self.trajectory_rows += 1;
        writeln!(
            self.trajectory,
            "{t:.6},{:.5},{:.5},{:.6}",
            pose.x, pose.y, pose.yaw
        )
    }

    /// One coverage row.
    pub fn coverage(&mut self, distance_m: f64, covered_m2: f64) -> io::Result<()> {
        self.coverage_rows += 1;
        writeln!(self.coverage, "{distance_m:.5},{covered_m2:.5}")
    }

    /// Rows written so far (trajectory, coverage).
    pub fn rows(&self) -> (u64, u64) {
        (self.trajectory_rows, self.coverage_rows)
    }

    /// Flushes if the last flush is older than a second.
    pub fn maybe_flush(&mut self) -> io::Result<()> {
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes both CSV files to the OS.
    pub fn flush(&mut self) -> io::Result<()> {
        self.last_flush = Instant::now();
        self.trajectory.flush()?;
        self.coverage.flush()
    }

    /// Writes `sim_summary.json` atomically.
    pub fn write_summary(&self, summary: &Summary) -> io::Result<()> {
        let path = self.dir.join(SUMMARY_FILE);
        let tmp = self.dir.join(format!("{SUMMARY_FILE}.tmp"));
        let json = serde_json::to_string_pretty(summary).map_err(io::Error::other)?;
        {
            let mut f = File::create(&tmp)?;
            f.write_all(json.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, &path)
    }
}

//! `aifnav install-units`: the systemd units of a robot PC, one per node plus
//! `aifnav.target`, written with the paths of this installation.
//!
//! Every unit is `Type=notify` (the node reports readiness and feeds the watchdog from its
//! loop), `Restart=on-failure`, runs as the dedicated user `aifnav` (a sysusers.d file is
//! written beside the units), reads the robot profile name and `ROS_DOMAIN_ID` from one
//! `EnvironmentFile`, and is hardened (`NoNewPrivileges`, `ProtectSystem=strict`, no
//! capabilities, a system-call filter). The nodes talk over iceoryx2, which keeps its
//! shared memory in `/dev/shm` and its bookkeeping under `/tmp/iceoryx2`: every unit sees
//! the host's (no `PrivateTmp`, no `RemoveIPC`), writable through `ReadWritePaths`.
//! Inference keeps its checkpoint and step journal, and perception its view journal, in
//! their `StateDirectory` (`/var/lib/aifnav`).
//!
//! The files in `configs/systemd/` are this module's output for the default paths; a test
//! keeps them equal.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Where the binary is and where the files go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnitPaths {
    /// The `aifnav` executable the units start (absolute).
    pub exe: PathBuf,
    /// The `EnvironmentFile` the units read (absolute).
    pub env_file: PathBuf,
}

impl UnitPaths {
    /// The paths of a normal installation: `/usr/local/bin/aifnav`, `/etc/aifnav/aifnav.env`.
    pub fn system_default() -> Self {
        Self {
            exe: PathBuf::from("/usr/local/bin/aifnav"),
            env_file: PathBuf::from("/etc/aifnav/aifnav.env"),
        }
    }
}

/// Which robot the stack drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bridge {
    /// A real robot: its ROS 2 drivers through `aifnav-gateway`.
    Gateway,
    /// The built-in simulator in real time (`aifnav-sim`).
    Sim,
}

impl Bridge {
    fn unit(self) -> &'static str {
        match self {
            Bridge::Gateway => "aifnav-gateway.service",
            Bridge::Sim => "aifnav-sim.service",
        }
    }
}

/// One node's unit: what differs between them.
struct NodeUnit {
    node: &'static str,
    description: &'static str,
    /// Extra arguments after `node NAME --prefix … --robot …`.
    args: &'static str,
    /// Units this one starts after.
    after: &'static str,
    /// The gateway speaks DDS over IP; every other node only needs Unix sockets.
    network: bool,
    /// Inference (checkpoint, step journal) and perception (view journal) keep their
    /// files in /var/lib/aifnav.
    state: bool,
    /// Real-time scheduling (`SCHED_FIFO` at this priority), set by systemd before the
    /// node starts and inherited by every thread it makes (`RestrictRealtime=yes` still
    /// forbids the node to raise it further). The gateway has it: on a loaded machine
    /// preemption, not its work, makes its p99 (`aifnav bench dds --sched-fifo`).
    realtime_priority: Option<u8>,
}

/// The gateway's `SCHED_FIFO` priority: above every time-shared task, below the kernel's
/// own real-time threads (50 and up) and the robot's drivers if they run at more.
const REALTIME_PRIORITY: u8 = 20;

const NODES: [NodeUnit; 5] = [
    NodeUnit {
        node: "gateway",
        description: "ROS 2 <-> iceoryx2 bridge to the robot's drivers and Nav2",
        args: "",
        after: "network-online.target",
        network: true,
        state: false,
        realtime_priority: Some(REALTIME_PRIORITY),
    },
    NodeUnit {
        node: "sim",
        description: "built-in simulator of a robot, in real time",
        args: " --realtime --world ${AIFNAV_WORLD}",
        after: "",
        network: false,
        state: false,
        realtime_priority: None,
    },
    NodeUnit {
        node: "perception",
        description: "panorama and scan to observations (view matching, free space)",
        args: " --views ${STATE_DIRECTORY}/views.journal",
        after: "",
        network: false,
        state: true,
        realtime_priority: None,
    },
    NodeUnit {
        node: "inference",
        description: "active-inference cognitive map, localisation and planning",
        args: " --checkpoint ${STATE_DIRECTORY}/model.ckpt",
        after: "aifnav-perception.service",
        network: false,
        state: true,
        realtime_priority: None,
    },
    NodeUnit {
        node: "control",
        description: "local planner: drives to the goal pose, reports reached or blocked",
        // A real robot (or the real-time simulator) does not wait for commands: control
        // answers every scan at once, zero velocity while idle.
        args: " --realtime",
        after: "aifnav-inference.service",
        network: false,
        state: false,
        realtime_priority: None,
    },
];

/// The hardening every unit shares.
const HARDENING: &str = "\
NoNewPrivileges=yes
ProtectSystem=strict
ProtectHome=yes
PrivateDevices=yes
DevicePolicy=closed
ProtectKernelTunables=yes
ProtectKernelModules=yes
ProtectKernelLogs=yes
ProtectControlGroups=yes
ProtectClock=yes
ProtectHostname=yes
ProtectProc=invisible
ProcSubset=pid
RestrictNamespaces=yes
RestrictRealtime=yes
RestrictSUIDSGID=yes
LockPersonality=yes
MemoryDenyWriteExecute=yes
KeyringMode=private
SystemCallArchitectures=native
SystemCallFilter=@system-service
SystemCallFilter=~@privileged @resources
CapabilityBoundingSet=
AmbientCapabilities=
UMask=0007
# iceoryx2: shared memory in /dev/shm, bookkeeping in /tmp/iceoryx2, the same for every
# unit of the stack (so no PrivateTmp, and the user's IPC objects survive a restart).
ReadWritePaths=/dev/shm /tmp
RemoveIPC=no
";

fn node_unit(n: &NodeUnit, paths: &UnitPaths) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "[Unit]");
    let _ = writeln!(s, "Description=aifnav {}: {}", n.node, n.description);
    let _ = writeln!(s, "PartOf=aifnav.target");
    if !n.after.is_empty() {
        let _ = writeln!(s, "After={}", n.after);
        if n.after.ends_with(".target") {
            let _ = writeln!(s, "Wants={}", n.after);
        }
    }
    let _ = writeln!(s, "StartLimitIntervalSec=60");
    let _ = writeln!(s, "StartLimitBurst=10");
    let _ = writeln!(s);
    let _ = writeln!(s, "[Service]");
    let _ = writeln!(s, "Type=notify");
    let _ = writeln!(s, "NotifyAccess=main");
    let _ = writeln!(s, "EnvironmentFile={}", paths.env_file.display());
    let _ = writeln!(
        s,
        "ExecStart={} node {} --prefix ${{AIFNAV_PREFIX}} --robot ${{AIFNAV_ROBOT}}{}",
        paths.exe.display(),
        n.node,
        n.args
    );
    let _ = writeln!(s, "Restart=on-failure");
    let _ = writeln!(s, "RestartSec=1");
    let _ = writeln!(s, "WatchdogSec=5");
    let _ = writeln!(s, "TimeoutStartSec=30");
    let _ = writeln!(s, "TimeoutStopSec=10");
    let _ = writeln!(s, "User=aifnav");
    let _ = writeln!(s, "Group=aifnav");
    if n.state {
        let _ = writeln!(s, "StateDirectory=aifnav");
        let _ = writeln!(s, "StateDirectoryMode=0750");
    }
    if let Some(p) = n.realtime_priority {
        let _ = writeln!(s, "CPUSchedulingPolicy=fifo");
        let _ = writeln!(s, "CPUSchedulingPriority={p}");
    }
    s.push_str(HARDENING);
    if n.network {
        let _ = writeln!(
            s,
            "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6 AF_NETLINK"
        );
    } else {
        let _ = writeln!(s, "PrivateNetwork=yes");
        let _ = writeln!(s, "RestrictAddressFamilies=AF_UNIX");
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "[Install]");
    let _ = writeln!(s, "WantedBy=aifnav.target");
    s
}

fn target_unit(bridge: Bridge) -> String {
    format!(
        "[Unit]\nDescription=aifnav navigation stack ({})\nWants={} aifnav-perception.service aifnav-inference.service aifnav-control.service\n\n[Install]\nWantedBy=multi-user.target\n",
        match bridge {
            Bridge::Gateway => "a ROS 2 robot through the gateway",
            Bridge::Sim => "the built-in simulator",
        },
        bridge.unit()
    )
}

/// The environment file: the robot profile, the service prefix, `ROS_DOMAIN_ID`.
pub fn env_file(robot: &str, world: &str, ros_domain_id: u32) -> String {
    format!(
        "# Read by every aifnav unit (EnvironmentFile=).\n\
         # A shipped robot profile name or an absolute path to a profile .toml.\n\
         AIFNAV_ROBOT={robot}\n\
         # iceoryx2 service prefix shared by the nodes of this stack.\n\
         AIFNAV_PREFIX=aifnav/\n\
         # The simulator's world (aifnav-sim only).\n\
         AIFNAV_WORLD={world}\n\
         # DDS domain of the robot's ROS 2 graph (aifnav-gateway).\n\
         ROS_DOMAIN_ID={ros_domain_id}\n"
    )
}

/// The sysusers.d entry of the dedicated user.
pub const SYSUSERS: &str = "# systemd-sysusers: the dedicated user of the aifnav units.\nu aifnav - \"aifnav navigation stack\" /var/lib/aifnav\n";

/// Every unit file, by file name.
pub fn units(paths: &UnitPaths, bridge: Bridge) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = NODES
        .iter()
        .map(|n| (format!("aifnav-{}.service", n.node), node_unit(n, paths)))
        .collect();
    v.push(("aifnav.target".to_string(), target_unit(bridge)));
    v
}

/// What `install-units` wrote.
#[derive(Debug, Clone)]
pub struct Installed {
    pub unit_dir: PathBuf,
    pub files: Vec<PathBuf>,
}

/// Why `install-units` failed.
#[derive(Debug, thiserror::Error)]
pub enum InstallError {
    /// The executable path is not absolute (systemd needs one).
    #[error("--exe {0}: systemd needs an absolute path")]
    RelativeExe(PathBuf),
    /// Writing a file failed.
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

fn write(path: &Path, text: &str) -> Result<(), InstallError> {
    let err = |source| InstallError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    std::fs::write(path, text).map_err(err)
}

/// Writes the units under `root` (`/` on a robot PC): `etc/systemd/system/`, the
/// environment file `etc/aifnav/aifnav.env` and `etc/sysusers.d/aifnav.conf`. The units
/// start `exe` and read the environment file at its place under `root`.
pub fn install(
    root: &Path,
    exe: &Path,
    robot: &str,
    world: &str,
    bridge: Bridge,
    ros_domain_id: u32,
) -> Result<Installed, InstallError> {
    if !exe.is_absolute() {
        return Err(InstallError::RelativeExe(exe.to_path_buf()));
    }
    let paths = UnitPaths {
        exe: exe.to_path_buf(),
        env_file: root.join("etc/aifnav/aifnav.env"),
    };
    let unit_dir = root.join("etc/systemd/system");
    let mut files = Vec::new();
    for (name, text) in units(&paths, bridge) {
        let p = unit_dir.join(name);
        write(&p, &text)?;
        files.push(p);
    }
    write(&paths.env_file, &env_file(robot, world, ros_domain_id))?;
    files.push(paths.env_file.clone());
    let sysusers = root.join("etc/sysusers.d/aifnav.conf");
    write(&sysusers, SYSUSERS)?;
    files.push(sysusers);
    Ok(Installed { unit_dir, files })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_node_has_a_unit_and_the_target_wants_the_bridge() {
        let u = units(&UnitPaths::system_default(), Bridge::Sim);
        let names: Vec<&str> = u.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "aifnav-gateway.service",
                "aifnav-sim.service",
                "aifnav-perception.service",
                "aifnav-inference.service",
                "aifnav-control.service",
                "aifnav.target"
            ]
        );
        let target = &u.last().unwrap().1;
        assert!(target.contains("Wants=aifnav-sim.service aifnav-perception.service"));
        let gw = units(&UnitPaths::system_default(), Bridge::Gateway);
        assert!(
            gw.last()
                .unwrap()
                .1
                .contains("Wants=aifnav-gateway.service")
        );
    }

    #[test]
    fn only_the_gateway_has_the_network_and_real_time_and_only_inference_and_perception_a_state_directory()
     {
        for (name, text) in units(&UnitPaths::system_default(), Bridge::Gateway) {
            if name == "aifnav.target" {
                continue;
            }
            assert_eq!(
                text.contains("PrivateNetwork=yes"),
                name != "aifnav-gateway.service",
                "{name}"
            );
            assert_eq!(
                text.contains("StateDirectory=aifnav"),
                name == "aifnav-inference.service" || name == "aifnav-perception.service",
                "{name}"
            );
            assert_eq!(
                text.contains("CPUSchedulingPolicy=fifo\nCPUSchedulingPriority=20\n"),
                name == "aifnav-gateway.service",
                "only the gateway runs real-time: {name}"
            );
            assert!(
                !text
                    .lines()
                    .any(|l| l.starts_with("PrivateTmp=") || l.starts_with("RemoveIPC=yes")),
                "{name} must share /tmp/iceoryx2 and /dev/shm"
            );
            assert!(text.contains("Type=notify") && text.contains("WatchdogSec="));
        }
    }

    #[test]
    fn a_relative_executable_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = install(
            dir.path(),
            Path::new("bin/aifnav"),
            "turtlebot3_waffle",
            "warehouse",
            Bridge::Gateway,
            0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("bin/aifnav"), "{e}");
    }
}

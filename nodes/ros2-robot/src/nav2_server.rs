//! Node `nav2-stand-in` (`aifnav node nav2-stand-in`): a stand-in for Nav2's
//! `navigate_to_pose` action server, with the stack's built-in controller
//! ([`aifnav_control::adapter::ControlCore`], real time) behind the action. It is what a
//! robot running Nav2 offers the gateway in nav2 mode, on DDS only:
//!
//! - it subscribes `topics.scan` and `topics.odom` over DDS (checked as the gateway checks
//!   them) and publishes `topics.cmd_vel` (`Twist` or `TwistStamped`) while it drives, as
//!   Nav2's controller server does: one command per scan, the last one a stop;
//! - it serves `topics.navigate_to_pose` (`nav2_msgs/action/NavigateToPose`, the build's
//!   distro, the profile's service mapping, the gateway's action QoS): a goal in
//!   `topics.odom_frame` with a finite position and a unit quaternion is accepted and
//!   driven (reached within `--goal-tolerance` m, by default `control.goal_tolerance`), any
//!   other is refused. A new goal preempts the one being driven, which ends ABORTED (as
//!   Nav2's simple action server does); feedback (the current pose, the distance left)
//!   goes out every [`FEEDBACK_EVERY_SCANS`] scans;
//! - the motion's end becomes the result: reached → SUCCEEDED, blocked or aborted (no
//!   progress, the motion timeout, lost odometry) → ABORTED (on Jazzy with error code
//!   [`UNKNOWN_ERROR`] and the reason); a cancel request for the goal ends it CANCELED at
//!   once (the next command is a stop). Results are sent when both the goal has ended and
//!   its `get_result` request is there, in either order.
//!
//! Not a Nav2: no costmaps, planner or behaviour tree, no `status` topic (the gateway
//! does not read it), and `behavior_tree` is ignored. One loop blocks in a mio poll on the
//! subscriptions and the action's three services; SIGINT/SIGTERM end it (within
//! [`SIGNAL_CHECK`]). With `--stats-file` the counters are written as JSON at the end.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use aifnav_config::{RobotProfile, RosServiceMapping};
use aifnav_control::adapter::{ControlCore, Mode, Output};
use aifnav_gateway::core::cmd_vel::{CmdVelConfig, RosCmdVel, translate_cmd_vel};
use aifnav_gateway::core::odom::{OdomConfig, translate_odom};
use aifnav_gateway::core::scan::{ScanConfig, scan_into};
use aifnav_gateway::nav2_action::server_qos;
use aifnav_gateway::process::{publisher, ros_name, subscription};
use aifnav_gateway::ros::msg::action_msgs::CancelGoalRequest as WireCancel;
use aifnav_gateway::ros::msg::geometry_msgs::{
    Point, Pose, PoseStamped, Quaternion, Twist, TwistStamped,
};
use aifnav_gateway::ros::msg::nav_msgs::Odometry;
use aifnav_gateway::ros::msg::nav2_msgs::{
    NAVIGATE_TO_POSE, NavigateToPoseFeedback, NavigateToPoseGoal,
};
use aifnav_gateway::ros::msg::sensor_msgs::LaserScan;
use aifnav_gateway::ros::msg::std_msgs::Header;
use aifnav_gateway::ros::{Distro, cdr, humble, jazzy};
use aifnav_messages::{MotionOutcome, Odom, Scan};
use aifnav_runtime::now_ns;
use clap::Parser;
use ros2_client::action::{
    ActionServer, CancelGoalResponse, GetResultResponse, GoalId, GoalInfo, GoalStatusEnum,
    SendGoalResponse,
};
use ros2_client::action_msgs::CancelGoalResponseEnum;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::service::RmwRequestId;
use ros2_client::{ActionTypeName, Message, Publisher, ServiceMapping, Subscription};
use serde::Serialize;

use crate::ros_node::{RobotError, RosNode, domain_id};
use crate::translate::stack_goal;

/// The ROS node name by default.
pub const DEFAULT_NODE_NAME: &str = "aifnav_nav2_stand_in";
/// Feedback is sent every this many scans of a goal.
pub const FEEDBACK_EVERY_SCANS: u64 = 5;
/// Jazzy's `NavigateToPose` error code of an ABORTED goal here (nav2's `UNKNOWN`).
pub const UNKNOWN_ERROR: u16 = 9000;
/// Longest wait of the loop, so a termination signal is seen.
pub const SIGNAL_CHECK: Duration = Duration::from_millis(100);

const TOKEN_SCAN: Token = Token(0);
const TOKEN_ODOM: Token = Token(1);
const TOKEN_GOAL: Token = Token(2);
const TOKEN_CANCEL: Token = Token(3);
const TOKEN_RESULT: Token = Token(4);

/// The command line of `aifnav node nav2-stand-in`.
#[derive(Debug, Parser)]
#[command(
    name = "aifnav-nav2-stand-in",
    about = "a stand-in navigate_to_pose server (Nav2's action) with the built-in controller behind it, on DDS"
)]
pub struct Args {
    /// The robot profile (`--prefix` is not used: this node speaks DDS only).
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// DDS domain (default: $ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub ros_domain_id: Option<u16>,
    /// Name of the server's ROS node.
    #[arg(long, default_value = DEFAULT_NODE_NAME)]
    pub node_name: String,
    /// Distance within which a goal is reached, metres (default: `control.goal_tolerance`).
    #[arg(long, value_parser = positive_metres)]
    pub goal_tolerance: Option<f64>,
    /// On the way out, write the counters as JSON here.
    #[arg(long, value_name = "FILE")]
    pub stats_file: Option<PathBuf>,
}

fn positive_metres(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s:?}: must be a positive number of metres")),
    }
}

/// What the server did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct ServerCounters {
    /// Goals received.
    pub goals: u64,
    /// Goals accepted.
    pub accepted: u64,
    /// Goals refused (frame, non-finite, not a unit quaternion).
    pub rejected: u64,
    /// Goals ended SUCCEEDED.
    pub succeeded: u64,
    /// Goals ended ABORTED (blocked, timed out, preempted).
    pub aborted: u64,
    /// Goals ended CANCELED.
    pub canceled: u64,
    /// Results sent.
    pub results_sent: u64,
    /// Feedback messages sent.
    pub feedbacks: u64,
    /// Velocity commands published.
    pub cmd_vels: u64,
    /// Scans taken.
    pub scans: u64,
    /// Odometry messages taken.
    pub odoms: u64,
    /// Scans or odometry refused by the checks, samples that did not decode.
    pub bad_inputs: u64,
    /// DDS writes or reads that failed.
    pub errors: u64,
}

/// The result message of the build's distro.
trait NavResult: Message + Clone + 'static {
    fn of(outcome: MotionOutcome, reason: &str) -> Self;
}

impl NavResult for jazzy::NavigateToPoseResult {
    fn of(outcome: MotionOutcome, reason: &str) -> Self {
        if outcome == MotionOutcome::Reached {
            Self::default()
        } else {
            Self {
                error_code: UNKNOWN_ERROR,
                error_msg: reason.to_owned(),
            }
        }
    }
}

impl NavResult for humble::NavigateToPoseResult {
    fn of(_: MotionOutcome, _: &str) -> Self {
        Self::default()
    }
}

/// The goal status a motion's end becomes.
pub fn status_of(outcome: MotionOutcome) -> GoalStatusEnum {
    match outcome {
        MotionOutcome::Reached => GoalStatusEnum::Succeeded,
        _ => GoalStatusEnum::Aborted,
    }
}

enum CmdPub {
    Twist(Publisher<Twist>),
    Stamped(Publisher<TwistStamped>),
}

impl CmdPub {
    fn publish(&self, cmd: RosCmdVel) -> Result<(), String> {
        match (self, cmd) {
            (CmdPub::Twist(p), RosCmdVel::Twist(t)) => p.publish(t).map_err(|e| format!("{e:?}")),
            (CmdPub::Stamped(p), RosCmdVel::Stamped(t)) => {
                p.publish(t).map_err(|e| format!("{e:?}"))
            }
            _ => Err("command type does not match the publisher".into()),
        }
    }
}

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// The robot.
    pub profile: RobotProfile,
    /// DDS domain.
    pub domain_id: u16,
    /// ROS node name.
    pub node_name: String,
    /// Reach radius of a goal, metres.
    pub goal_tolerance: f64,
}

/// A goal the server knows: driven, or ended and waiting for its result request.
struct Known<R> {
    /// The stack seq it is driven under.
    seq: u64,
    /// Its end (status and result) once it ended.
    end: Option<(GoalStatusEnum, R)>,
    /// Its `get_result` requests not answered yet.
    waiting: Vec<RmwRequestId>,
}

struct Server<R: NavResult> {
    cfg: ServerConfig,
    action: ActionServer<NavigateToPoseGoal, R, NavigateToPoseFeedback>,
    scan_sub: Subscription<LaserScan>,
    odom_sub: Subscription<Odometry>,
    cmd: CmdPub,
    control: ControlCore,
    scan: Box<Scan>,
    odom: Option<Odom>,
    outputs: Vec<Output>,
    /// The goal being driven: its id, seq and the scans since it began.
    active: Option<(GoalId, u64, u64)>,
    known: BTreeMap<u64, (GoalId, Known<R>)>,
    next_seq: u64,
    c: ServerCounters,
    logged: [bool; 4],
}

fn goal_id_bytes(id: &GoalId) -> [u8; 16] {
    *id.uuid.as_bytes()
}

impl<R: NavResult> Server<R> {
    fn warn_once(&mut self, i: usize, msg: String) {
        if !self.logged[i] {
            self.logged[i] = true;
            tracing::warn!("{msg}");
        } else {
            tracing::debug!("{msg}");
        }
    }

    fn seq_of(&self, id: &GoalId) -> Option<u64> {
        self.known
            .iter()
            .find_map(|(&seq, (g, _))| (g == id).then_some(seq))
    }

    /// Ends goal `seq` with `status` and sends its result to whoever waits for it.
    fn end(&mut self, seq: u64, status: GoalStatusEnum, result: R) {
        match status {
            GoalStatusEnum::Succeeded => self.c.succeeded += 1,
            GoalStatusEnum::Canceled => self.c.canceled += 1,
            _ => self.c.aborted += 1,
        }
        if self.active.is_some_and(|(_, s, _)| s == seq) {
            self.active = None;
        }
        if let Some((_, k)) = self.known.get_mut(&seq) {
            k.end = Some((status, result));
        }
        tracing::info!(seq, ?status, "goal ended");
        self.send_results();
    }

    /// Answers every result request whose goal has ended; forgets goals answered.
    fn send_results(&mut self) {
        let mut failures = Vec::new();
        let mut sent = 0;
        self.known.retain(|_, (_, k)| {
            let Some((status, result)) = &k.end else {
                return true;
            };
            if k.waiting.is_empty() {
                return true;
            }
            for req in k.waiting.drain(..) {
                let resp = GetResultResponse {
                    status: *status,
                    result: result.clone(),
                };
                match self.action.send_result(req, resp) {
                    Ok(()) => sent += 1,
                    Err(e) => failures.push(format!("cannot send a result: {e:?}")),
                }
            }
            false
        });
        self.c.results_sent += sent;
        for f in failures {
            self.c.errors += 1;
            self.warn_once(0, f);
        }
    }

    fn take_goals(&mut self) {
        loop {
            let (req, g) = match self.action.receive_goal() {
                Ok(Some(x)) => x,
                Ok(None) => return,
                Err(e) => {
                    self.c.errors += 1;
                    self.warn_once(0, format!("goal request: {e}"));
                    return;
                }
            };
            self.c.goals += 1;
            let seq = self.next_seq;
            let odom_frame = self.cfg.profile.topics.odom_frame.clone();
            let goal = stack_goal(&g.goal, &odom_frame, seq, self.cfg.goal_tolerance);
            let accepted = goal.is_ok();
            let resp = SendGoalResponse {
                accepted,
                stamp: ros2_client::builtin_interfaces::Time::now(),
            };
            if let Err(e) = self.action.send_goal_response(req, resp) {
                self.c.errors += 1;
                self.warn_once(0, format!("cannot answer a goal: {e:?}"));
                continue;
            }
            let goal = match goal {
                Ok(goal) => goal,
                Err(e) => {
                    self.c.rejected += 1;
                    tracing::warn!("goal refused: {e}");
                    continue;
                }
            };
            self.next_seq += 1;
            self.c.accepted += 1;
            // Nav2 preempts: the goal driven so far ends ABORTED.
            if let Some((_, old, _)) = self.active {
                self.control.cancel();
                self.end(
                    old,
                    GoalStatusEnum::Aborted,
                    R::of(MotionOutcome::Aborted, "preempted by a new goal"),
                );
            }
            self.known.insert(
                seq,
                (
                    g.goal_id,
                    Known {
                        seq,
                        end: None,
                        waiting: Vec::new(),
                    },
                ),
            );
            let mut out = std::mem::take(&mut self.outputs);
            self.control.on_goal(&goal, &mut out, now_ns());
            out.clear();
            self.outputs = out;
            self.active = Some((g.goal_id, seq, 0));
            tracing::info!(seq, x = goal.x, y = goal.y, yaw = goal.yaw, "goal accepted");
        }
    }

    fn take_result_requests(&mut self) {
        loop {
            match self.action.receive_result_request() {
                Ok(Some((req, r))) => match self.seq_of(&r.goal_id) {
                    Some(seq) => {
                        if let Some((_, k)) = self.known.get_mut(&seq) {
                            debug_assert_eq!(k.seq, seq);
                            k.waiting.push(req);
                        }
                    }
                    None => {
                        // Unknown (or long answered): ROS answers UNKNOWN status.
                        let resp = GetResultResponse {
                            status: GoalStatusEnum::Unknown,
                            result: R::of(MotionOutcome::Aborted, "unknown goal"),
                        };
                        if let Err(e) = self.action.send_result(req, resp) {
                            self.c.errors += 1;
                            self.warn_once(0, format!("cannot send a result: {e:?}"));
                        }
                    }
                },
                Ok(None) => break,
                Err(e) => {
                    self.c.errors += 1;
                    self.warn_once(0, format!("result request: {e}"));
                    break;
                }
            }
        }
        self.send_results();
    }

    fn take_cancels(&mut self) {
        loop {
            let (req, c) = match self.action.receive_cancel_request() {
                Ok(Some(x)) => x,
                Ok(None) => return,
                Err(e) => {
                    self.c.errors += 1;
                    self.warn_once(0, format!("cancel request: {e}"));
                    return;
                }
            };
            // ros2-client keeps the request's goal id private: read it from its wire form.
            let wanted = cdr::to_payload(&c)
                .ok()
                .and_then(|b| cdr::from_payload::<WireCancel>(&b).ok())
                .map(|w| w.goal_info.goal_id.uuid);
            let target = self.active.filter(|(id, _, _)| {
                wanted.is_some_and(|w| w == [0; 16] || w == goal_id_bytes(id))
            });
            let resp = match target {
                Some((id, seq, _)) => {
                    self.control.cancel();
                    let resp = CancelGoalResponse {
                        return_code: CancelGoalResponseEnum::None,
                        goals_canceling: vec![GoalInfo {
                            goal_id: id,
                            stamp: ros2_client::builtin_interfaces::Time::now(),
                        }],
                    };
                    self.end(
                        seq,
                        GoalStatusEnum::Canceled,
                        R::of(MotionOutcome::Aborted, "canceled"),
                    );
                    resp
                }
                None => CancelGoalResponse {
                    return_code: if wanted.is_some() {
                        CancelGoalResponseEnum::GoalTerminated
                    } else {
                        CancelGoalResponseEnum::UnknownGoal
                    },
                    goals_canceling: Vec::new(),
                },
            };
            if let Err(e) = self.action.send_cancel_response(req, resp) {
                self.c.errors += 1;
                self.warn_once(0, format!("cannot answer a cancel: {e:?}"));
            }
        }
    }

    fn take_odom(&mut self) {
        let cfg = OdomConfig {
            frame_id: Some(self.cfg.profile.topics.odom_frame.clone()),
            ..OdomConfig::default()
        };
        loop {
            match self.odom_sub.take() {
                Ok(Some((o, _))) => match translate_odom(&o, &cfg, now_ns()) {
                    Ok(o) => {
                        self.c.odoms += 1;
                        self.odom = Some(o);
                        self.control.on_odom(&o);
                    }
                    Err(e) => {
                        self.c.bad_inputs += 1;
                        self.warn_once(1, format!("odometry refused: {e}"));
                    }
                },
                Ok(None) => return,
                Err(e) => {
                    self.c.bad_inputs += 1;
                    self.warn_once(1, format!("odometry does not decode: {e}"));
                    return;
                }
            }
        }
    }

    fn take_scans(&mut self) {
        let cmd_cfg = CmdVelConfig {
            stamped: self.cfg.profile.topics.cmd_vel_stamped,
            frame_id: self.cfg.profile.topics.base_frame.clone(),
        };
        loop {
            let ros = match self.scan_sub.take() {
                Ok(Some((s, _))) => s,
                Ok(None) => return,
                Err(e) => {
                    self.c.bad_inputs += 1;
                    self.warn_once(2, format!("scan does not decode: {e}"));
                    return;
                }
            };
            if let Err(e) = scan_into(&ros, &ScanConfig::default(), now_ns(), &mut self.scan) {
                self.c.bad_inputs += 1;
                self.warn_once(2, format!("scan refused: {e}"));
                continue;
            }
            self.c.scans += 1;
            let driving = self.active.is_some();
            let mut out = std::mem::take(&mut self.outputs);
            self.control.on_scan(&self.scan, &mut out, now_ns());
            for o in out.drain(..) {
                match o {
                    Output::Cmd(cmd) if driving => {
                        match translate_cmd_vel(&cmd, &cmd_cfg, now_ns()) {
                            Ok(ros_cmd) => match self.cmd.publish(ros_cmd) {
                                Ok(()) => self.c.cmd_vels += 1,
                                Err(e) => {
                                    self.c.errors += 1;
                                    self.warn_once(3, format!("cannot publish cmd_vel: {e}"));
                                }
                            },
                            Err(e) => {
                                self.c.errors += 1;
                                self.warn_once(3, format!("command not sent: {e}"));
                            }
                        }
                    }
                    Output::Cmd(_) => {}
                    Output::Result(r) => {
                        let outcome = r.outcome().unwrap_or(MotionOutcome::Aborted);
                        if self.active.is_some_and(|(_, s, _)| s == r.seq) {
                            let reason = format!("{outcome:?} after {:.2} m", r.distance);
                            self.end(r.seq, status_of(outcome), R::of(outcome, &reason));
                        }
                    }
                }
            }
            self.outputs = out;
            self.feedback();
        }
    }

    /// Feedback on the goal being driven, every [`FEEDBACK_EVERY_SCANS`] scans.
    fn feedback(&mut self) {
        let Some((id, seq, n)) = self.active else {
            return;
        };
        self.active = Some((id, seq, n + 1));
        if !n.is_multiple_of(FEEDBACK_EVERY_SCANS) {
            return;
        }
        let (Some(o), Some(g)) = (self.odom, self.control.goal().copied()) else {
            return;
        };
        let feedback = NavigateToPoseFeedback {
            current_pose: PoseStamped {
                header: Header {
                    stamp: aifnav_gateway::ros::msg::builtin_interfaces::Time::from_nanos(
                        o.stamps.sensor_ns,
                    ),
                    frame_id: self.cfg.profile.topics.odom_frame.clone(),
                },
                pose: Pose {
                    position: Point {
                        x: o.x,
                        y: o.y,
                        z: 0.0,
                    },
                    orientation: Quaternion::from_yaw(o.yaw),
                },
            },
            distance_remaining: (g.x - o.x).hypot(g.y - o.y) as f32,
            ..NavigateToPoseFeedback::default()
        };
        match self.action.send_feedback(id, feedback) {
            Ok(()) => self.c.feedbacks += 1,
            Err(e) => {
                self.c.errors += 1;
                self.warn_once(0, format!("cannot send feedback: {e:?}"));
            }
        }
    }
}

fn service_mapping(m: RosServiceMapping) -> ServiceMapping {
    match m {
        RosServiceMapping::Enhanced => ServiceMapping::Enhanced,
        RosServiceMapping::Cyclone => ServiceMapping::Cyclone,
        RosServiceMapping::Basic => ServiceMapping::Basic,
    }
}

fn serve<R: NavResult>(
    cfg: &ServerConfig,
    node: &mut RosNode,
    stop: Option<&AtomicBool>,
) -> Result<ServerCounters, RobotError> {
    let t = &cfg.profile.topics;
    let n = |field, name: &str| ros_name(field, name, &cfg.node_name);
    let action_name = n("topics.navigate_to_pose", &t.navigate_to_pose)?;
    let scan_n = n("topics.scan", &t.scan)?;
    let odom_n = n("topics.odom", &t.odom)?;
    let cmd_n = n("topics.cmd_vel", &t.cmd_vel)?;
    let ros = &mut node.node;
    let mut action: ActionServer<NavigateToPoseGoal, R, NavigateToPoseFeedback> = ros
        .create_action_server(
            service_mapping(t.service_mapping),
            &action_name,
            &ActionTypeName::new(NAVIGATE_TO_POSE.0, NAVIGATE_TO_POSE.1),
            server_qos(),
        )
        .map_err(|source| RobotError::ActionServer {
            name: action_name.to_string(),
            source,
        })?;
    let mut scan_sub = subscription::<LaserScan>(ros, &scan_n, &t.qos.scan)?;
    let mut odom_sub = subscription::<Odometry>(ros, &odom_n, &t.qos.odom)?;
    let cmd = if t.cmd_vel_stamped {
        CmdPub::Stamped(publisher(ros, &cmd_n, &t.qos.cmd_vel)?)
    } else {
        CmdPub::Twist(publisher(ros, &cmd_n, &t.qos.cmd_vel)?)
    };
    let mut poll = Poll::new().map_err(RobotError::Poll)?;
    {
        let reg = poll.registry();
        let r = reg
            .register(&mut scan_sub, TOKEN_SCAN, Interest::READABLE)
            .and_then(|()| reg.register(&mut odom_sub, TOKEN_ODOM, Interest::READABLE))
            .and_then(|()| reg.register(action.goal_server(), TOKEN_GOAL, Interest::READABLE))
            .and_then(|()| reg.register(action.cancel_server(), TOKEN_CANCEL, Interest::READABLE))
            .and_then(|()| reg.register(action.result_server(), TOKEN_RESULT, Interest::READABLE));
        r.map_err(RobotError::Poll)?;
    }
    node.spin()?;
    tracing::info!(
        action = %action_name,
        distro = %Distro::DEFAULT,
        robot = %cfg.profile.name,
        domain = cfg.domain_id,
        goal_tolerance = cfg.goal_tolerance,
        "nav2 stand-in ready: navigate_to_pose driven by the built-in controller over DDS"
    );
    let mut s = Server {
        cfg: cfg.clone(),
        action,
        scan_sub,
        odom_sub,
        cmd,
        control: ControlCore::new(&cfg.profile, Mode::RealTime),
        scan: Box::default(),
        odom: None,
        outputs: Vec::new(),
        active: None,
        known: BTreeMap::new(),
        next_seq: 1,
        c: ServerCounters::default(),
        logged: [false; 4],
    };
    let mut events = Events::with_capacity(16);
    while !aifnav_transport::termination_requested()
        && !stop.is_some_and(|s| s.load(Ordering::SeqCst))
    {
        match poll.poll(&mut events, Some(SIGNAL_CHECK)) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(RobotError::Poll(e)),
        }
        s.take_goals();
        s.take_cancels();
        s.take_result_requests();
        s.take_odom();
        s.take_scans();
    }
    // A last stop if a goal was being driven.
    if let Some((_, seq, _)) = s.active {
        s.control.cancel();
        s.end(
            seq,
            GoalStatusEnum::Aborted,
            R::of(MotionOutcome::Aborted, "server stopping"),
        );
        let stop = aifnav_messages::CmdVel::stop(aifnav_messages::StampChain::default());
        let cmd_cfg = CmdVelConfig {
            stamped: t.cmd_vel_stamped,
            frame_id: t.base_frame.clone(),
        };
        if let Ok(c) = translate_cmd_vel(&stop, &cmd_cfg, now_ns()) {
            let _ = s.cmd.publish(c);
        }
    }
    let c = s.c;
    tracing::info!(
        goals = c.goals,
        accepted = c.accepted,
        succeeded = c.succeeded,
        aborted = c.aborted,
        canceled = c.canceled,
        cmd_vels = c.cmd_vels,
        "nav2 stand-in stopped"
    );
    Ok(c)
}

/// Runs the server until SIGINT/SIGTERM, or until `stop` is set (seen within
/// [`SIGNAL_CHECK`]); returns its counters.
pub fn run(cfg: &ServerConfig, stop: Option<&AtomicBool>) -> Result<ServerCounters, RobotError> {
    // iceoryx2's SIGINT/SIGTERM handler, the one the loop obeys, is installed on the
    // first check: before the DDS threads start.
    let _ = aifnav_transport::termination_requested();
    let mut node = RosNode::open(cfg.domain_id, &cfg.node_name)?;
    let r = match Distro::DEFAULT {
        Distro::Jazzy => serve::<jazzy::NavigateToPoseResult>(cfg, &mut node, stop),
        Distro::Humble => serve::<humble::NavigateToPoseResult>(cfg, &mut node, stop),
    };
    node.shutdown();
    r
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> Result<(), RobotError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let args = Args::parse_from(argv);
    let (_, profile) = args
        .stack
        .resolve()
        .map_err(aifnav_gateway::GatewayError::from)?;
    let cfg = ServerConfig {
        goal_tolerance: args
            .goal_tolerance
            .unwrap_or(profile.control.goal_tolerance),
        profile,
        domain_id: domain_id(args.ros_domain_id)?,
        node_name: args.node_name.clone(),
    };
    let counters = run(&cfg, None)?;
    if let Some(path) = &args.stats_file
        && let Err(e) = aifnav_gateway::process::write_stats_file(path, &counters)
    {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcomes_become_statuses_and_results() {
        assert_eq!(status_of(MotionOutcome::Reached), GoalStatusEnum::Succeeded);
        assert_eq!(status_of(MotionOutcome::Blocked), GoalStatusEnum::Aborted);
        assert_eq!(status_of(MotionOutcome::Aborted), GoalStatusEnum::Aborted);
        let ok = jazzy::NavigateToPoseResult::of(MotionOutcome::Reached, "");
        assert_eq!(ok.error_code, jazzy::NavigateToPoseResult::NONE);
        let blocked = jazzy::NavigateToPoseResult::of(MotionOutcome::Blocked, "Blocked after 1 m");
        assert_eq!(
            (blocked.error_code, blocked.error_msg.as_str()),
            (UNKNOWN_ERROR, "Blocked after 1 m")
        );
    }
}

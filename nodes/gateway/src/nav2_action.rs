//! The `navigate_to_pose` action client of Nav2 mode, driven from the gateway's loop
//! without blocking: [`Nav2Action::poll`] is called on every turn (the loop ticks while
//! Nav2 mode is on) and reports what happened as [`ActionEvent`]s; the bookkeeping that
//! turns them into motion results is [`crate::core::nav2::Nav2Tracker`].
//!
//! - Before the first goal it waits for the action server: its goal, result and cancel
//!   services must be matched. A goal given before is held (only the newest) and sent
//!   then.
//! - Each goal: `send_goal` → the goal response (accepted or rejected) → `get_result`
//!   at once (Nav2 answers when the goal ends) → the result with its status. Feedback is
//!   followed and counted.
//! - A cancel of a goal not yet accepted is sent as soon as it is accepted.
//!
//! Responses are matched to their request ids here: ros2-client's `receive_goal_response`
//! and `receive_result` drop responses to other requests, which with a replaced goal in
//! flight loses one.

use std::collections::BTreeMap;
use std::task::{Context as TaskContext, Poll as TaskPoll};

use ros2_client::action::{ActionClient, ActionClientQosPolicies, ActionServerQosPolicies, GoalId};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::service::RmwRequestId;
use ros2_client::{ActionTypeName, Name, Node, QosProfile, ServiceMapping};

use crate::ros::msg::nav2_msgs::{NAVIGATE_TO_POSE, NavigateToPoseFeedback, NavigateToPoseGoal};
use crate::ros::{NavigateToPoseResult, humble, jazzy};

/// What the action did since the last poll.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionEvent {
    /// The action server is matched (once).
    ServerReady,
    /// Nav2 accepted the goal of stack goal `seq`.
    Accepted(u64),
    /// Nav2 refused it.
    Rejected(u64),
    /// Progress on it.
    Feedback(u64, Box<NavigateToPoseFeedback>),
    /// It ended with `status` (an `action_msgs/GoalStatus` code).
    Result {
        /// The stack goal's `seq`.
        seq: u64,
        /// The status code.
        status: i8,
        /// The result.
        result: NavigateToPoseResult,
    },
    /// Nav2 answered a cancel request (`action_msgs/srv/CancelGoal` return code).
    CancelAnswered(u64, i8),
    /// A DDS write or read failed.
    Error(String),
}

#[derive(Debug, Clone, Copy)]
enum Phase {
    /// Goal request sent, no response yet.
    Requested { request: RmwRequestId },
    /// Accepted; its result was requested.
    Accepted { result_request: RmwRequestId },
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    goal_id: GoalId,
    phase: Phase,
    cancel: bool,
}

/// The action client over either distro's result type.
pub struct Nav2Action {
    inner: Inner,
    server_ready: bool,
    held: Option<(u64, NavigateToPoseGoal)>,
    goals: BTreeMap<u64, InFlight>,
    cancels: BTreeMap<RmwRequestId, u64>,
    feedbacks: u64,
}

enum Inner {
    Jazzy(ActionClient<NavigateToPoseGoal, jazzy::NavigateToPoseResult, NavigateToPoseFeedback>),
    Humble(ActionClient<NavigateToPoseGoal, humble::NavigateToPoseResult, NavigateToPoseFeedback>),
}

/// Calls `$body` with `$c` bound to the client of either distro.
macro_rules! with_client {
    ($inner:expr, $c:ident => $body:expr) => {
        match $inner {
            Inner::Jazzy($c) => $body,
            Inner::Humble($c) => $body,
        }
    };
}

/// The QoS of ROS 2 actions (rcl_action's defaults): services and feedback reliable and
/// volatile, depth 10; the status transient-local, depth 1.
fn qos_profiles() -> (QosProfile, QosProfile) {
    let reliable = QosProfile::subscription_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Fail,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 });
    let status = reliable
        .clone()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 });
    (reliable, status)
}

/// The action client's QoS.
pub fn client_qos() -> ActionClientQosPolicies {
    let (reliable, status) = qos_profiles();
    ActionClientQosPolicies {
        goal_service: reliable.clone(),
        result_service: reliable.clone(),
        cancel_service: reliable.clone(),
        feedback_subscription: reliable,
        status_subscription: status,
    }
}

/// The QoS of a `navigate_to_pose` server that matches [`client_qos`] (a stand-in's).
pub fn server_qos() -> ActionServerQosPolicies {
    let (reliable, status) = qos_profiles();
    ActionServerQosPolicies {
        goal_service: reliable.clone(),
        result_service: reliable.clone(),
        cancel_service: reliable.clone(),
        feedback_publisher: reliable,
        status_publisher: status,
    }
}

/// Whether `f` is ready at its first poll: for ros2-client's `wait_for_service`, whether
/// the service is matched now (it registers for match events and checks; with nothing
/// matched it is pending and is dropped here).
fn ready_now<F: std::future::Future>(f: F) -> bool {
    let mut f = std::pin::pin!(f);
    let mut cx = TaskContext::from_waker(std::task::Waker::noop());
    matches!(f.as_mut().poll(&mut cx), TaskPoll::Ready(_))
}

impl Nav2Action {
    /// The client of action `name`, with `jazzy`'s result type or Humble's.
    pub fn new(
        node: &mut Node,
        mapping: ServiceMapping,
        name: &Name,
        jazzy: bool,
    ) -> Result<Self, ros2_client::CreateError> {
        let ty = ActionTypeName::new(NAVIGATE_TO_POSE.0, NAVIGATE_TO_POSE.1);
        let inner = if jazzy {
            Inner::Jazzy(node.create_action_client(mapping, name, &ty, client_qos())?)
        } else {
            Inner::Humble(node.create_action_client(mapping, name, &ty, client_qos())?)
        };
        Ok(Self {
            inner,
            server_ready: false,
            held: None,
            goals: BTreeMap::new(),
            cancels: BTreeMap::new(),
            feedbacks: 0,
        })
    }

    /// Whether the action server has been matched.
    pub fn server_ready(&self) -> bool {
        self.server_ready
    }

    /// Feedback messages received for our goals.
    pub fn feedbacks(&self) -> u64 {
        self.feedbacks
    }

    /// Goals sent and not ended.
    pub fn in_flight(&self) -> usize {
        self.goals.len()
    }

    /// Sends `goal` for stack goal `seq`, or holds it until the server is there (a held
    /// goal is replaced by the next).
    pub fn send(&mut self, seq: u64, goal: NavigateToPoseGoal, events: &mut Vec<ActionEvent>) {
        if !self.server_ready {
            self.held = Some((seq, goal));
            return;
        }
        match with_client!(&self.inner, c => c.send_goal(goal).map_err(|e| e.to_string())) {
            Ok((request, goal_id)) => {
                self.goals.insert(
                    seq,
                    InFlight {
                        goal_id,
                        phase: Phase::Requested { request },
                        cancel: false,
                    },
                );
            }
            Err(e) => events.push(ActionEvent::Error(format!(
                "cannot send the goal of seq {seq}: {e}"
            ))),
        }
    }

    /// Cancels the goal of `seq`: a held one is dropped, one not yet accepted is canceled
    /// once it is.
    pub fn cancel(&mut self, seq: u64, events: &mut Vec<ActionEvent>) {
        if self.held.as_ref().is_some_and(|(s, _)| *s == seq) {
            self.held = None;
            return;
        }
        let Some(g) = self.goals.get_mut(&seq) else {
            return;
        };
        match g.phase {
            Phase::Requested { .. } => g.cancel = true,
            Phase::Accepted { .. } => {
                let goal_id = g.goal_id;
                self.send_cancel(seq, goal_id, events);
            }
        }
    }

    fn send_cancel(&mut self, seq: u64, goal_id: GoalId, events: &mut Vec<ActionEvent>) {
        match with_client!(&self.inner, c => c.cancel_goal(goal_id).map_err(|e| e.to_string())) {
            Ok(request) => {
                self.cancels.insert(request, seq);
            }
            Err(e) => events.push(ActionEvent::Error(format!(
                "cannot cancel the goal of seq {seq}: {e}"
            ))),
        }
    }

    /// Everything that happened since the last call, in `events`. Whether the server is
    /// there is checked only while it is not and `graph_changed` (the node's discovery
    /// saw a change since the last call; each check registers a listener for its events).
    pub fn poll(&mut self, node: &Node, graph_changed: bool, events: &mut Vec<ActionEvent>) {
        if !self.server_ready {
            if !graph_changed {
                return;
            }
            let ready = with_client!(&self.inner, c => {
                ready_now(c.goal_client().wait_for_service(node))
                    && ready_now(c.result_client().wait_for_service(node))
                    && ready_now(c.cancel_client().wait_for_service(node))
            });
            if !ready {
                return;
            }
            self.server_ready = true;
            events.push(ActionEvent::ServerReady);
            if let Some((seq, goal)) = self.held.take() {
                self.send(seq, goal, events);
            }
        }
        self.poll_goal_responses(events);
        self.poll_results(events);
        self.poll_cancel_responses(events);
        self.poll_feedback(events);
    }

    fn seq_of_request(&self, request: RmwRequestId) -> Option<u64> {
        self.goals.iter().find_map(|(&seq, g)| match g.phase {
            Phase::Requested { request: r } if r == request => Some(seq),
            _ => None,
        })
    }

    fn poll_goal_responses(&mut self, events: &mut Vec<ActionEvent>) {
        loop {
            let r = with_client!(&self.inner, c => c.goal_client().receive_response());
            let (request, response) = match r {
                Ok(Some(x)) => x,
                Ok(None) => return,
                Err(e) => {
                    events.push(ActionEvent::Error(format!("goal response: {e}")));
                    return;
                }
            };
            let Some(seq) = self.seq_of_request(request) else {
                continue;
            };
            if !response.accepted {
                self.goals.remove(&seq);
                events.push(ActionEvent::Rejected(seq));
                continue;
            }
            events.push(ActionEvent::Accepted(seq));
            let Some(&InFlight {
                goal_id, cancel, ..
            }) = self.goals.get(&seq)
            else {
                continue;
            };
            match with_client!(&self.inner, c => c.request_result(goal_id).map_err(|e| e.to_string()))
            {
                Ok(result_request) => {
                    if let Some(g) = self.goals.get_mut(&seq) {
                        g.phase = Phase::Accepted { result_request };
                    }
                }
                Err(e) => {
                    self.goals.remove(&seq);
                    events.push(ActionEvent::Error(format!(
                        "cannot request the result of seq {seq}: {e}"
                    )));
                    continue;
                }
            }
            if cancel {
                self.send_cancel(seq, goal_id, events);
            }
        }
    }

    fn poll_results(&mut self, events: &mut Vec<ActionEvent>) {
        loop {
            let r = match &self.inner {
                Inner::Jazzy(c) => c.result_client().receive_response().map(|o| {
                    o.map(|(id, r)| (id, r.status as i8, NavigateToPoseResult::Jazzy(r.result)))
                }),
                Inner::Humble(c) => c.result_client().receive_response().map(|o| {
                    o.map(|(id, r)| (id, r.status as i8, NavigateToPoseResult::Humble(r.result)))
                }),
            };
            let (request, status, result) = match r {
                Ok(Some(x)) => x,
                Ok(None) => return,
                Err(e) => {
                    events.push(ActionEvent::Error(format!("result response: {e}")));
                    return;
                }
            };
            let seq = self.goals.iter().find_map(|(&seq, g)| match g.phase {
                Phase::Accepted { result_request } if result_request == request => Some(seq),
                _ => None,
            });
            if let Some(seq) = seq {
                self.goals.remove(&seq);
                events.push(ActionEvent::Result {
                    seq,
                    status,
                    result,
                });
            }
        }
    }

    fn poll_cancel_responses(&mut self, events: &mut Vec<ActionEvent>) {
        loop {
            let r = with_client!(&self.inner, c => c.cancel_client().receive_response());
            match r {
                Ok(Some((request, response))) => {
                    if let Some(seq) = self.cancels.remove(&request) {
                        events.push(ActionEvent::CancelAnswered(seq, response.return_code as i8));
                    }
                }
                Ok(None) => return,
                Err(e) => {
                    events.push(ActionEvent::Error(format!("cancel response: {e}")));
                    return;
                }
            }
        }
    }

    fn poll_feedback(&mut self, events: &mut Vec<ActionEvent>) {
        loop {
            let r = with_client!(&self.inner, c => c.feedback_subscription().take());
            match r {
                Ok(Some((m, _))) => {
                    let seq = self
                        .goals
                        .iter()
                        .find_map(|(&seq, g)| (g.goal_id == m.goal_id).then_some(seq));
                    if let Some(seq) = seq {
                        self.feedbacks += 1;
                        events.push(ActionEvent::Feedback(seq, Box::new(m.feedback)));
                    }
                }
                Ok(None) => return,
                Err(e) => {
                    events.push(ActionEvent::Error(format!("feedback: {e}")));
                    return;
                }
            }
        }
    }
}

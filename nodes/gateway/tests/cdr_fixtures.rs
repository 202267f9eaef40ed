//! Every ROS type of the gateway, for Humble and Jazzy, against bytes made by the
//! independent serializer rosbags (`fixtures/make_cdr_fixtures.py`, pinned in
//! `fixtures/requirements.txt`): the JSON value of each fixture is read into the gateway's
//! struct, serialized as ros2-client sends it, and compared byte for byte with the
//! fixture; the fixture is also decoded and compared with the value. The same is done for
//! the NavigateToPose service and feedback types as ros2-client's action structs carry the
//! gateway's types (`SendGoalRequest<G>`, `GetResultResponse<R>`, …).

use std::collections::BTreeSet;
use std::fmt::Debug;
use std::path::{Path, PathBuf};

use aifnav_gateway::ros::cdr::{from_payload, to_payload};
use aifnav_gateway::ros::msg::RosMessage;
use aifnav_gateway::ros::msg::{
    action_msgs as act, builtin_interfaces as bi, geometry_msgs as geo, nav_msgs as nav,
    nav2_msgs as nav2, sensor_msgs as sen, std_msgs as std_, unique_identifier_msgs as uid,
    visualization_msgs as vis,
};
use aifnav_gateway::ros::{Distro, humble, jazzy};
use serde::Serialize;
use serde::de::DeserializeOwned;

fn fixtures_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cdr")
}

struct Entry {
    distro: Distro,
    ros_type: String,
    bytes: Vec<u8>,
    value: serde_json::Value,
    /// A service/topic type behind the action, carried by ros2-client's own structs.
    action_wrapper: bool,
}

fn entries() -> Vec<Entry> {
    let dir = fixtures_dir();
    let text = std::fs::read_to_string(dir.join("index.json")).expect("fixtures/cdr/index.json");
    let index: serde_json::Value = serde_json::from_str(&text).expect("index.json is JSON");
    index["fixtures"]
        .as_array()
        .expect("index.json has a fixtures array")
        .iter()
        .map(|f| {
            let file = f["file"].as_str().expect("fixture file");
            let bytes = std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(
                Some(bytes.len() as u64),
                f["len"].as_u64(),
                "{file}: length"
            );
            Entry {
                distro: serde_json::from_value(f["distro"].clone()).expect("distro"),
                ros_type: f["type"].as_str().expect("type").to_owned(),
                bytes,
                value: f["value"].clone(),
                action_wrapper: f["action_wrapper"].as_bool().unwrap_or(false),
            }
        })
        .collect()
}

/// Compares one type; returns what went wrong.
fn check<T>(e: &Entry) -> Result<(), String>
where
    T: RosMessage + Serialize + DeserializeOwned + PartialEq + Debug + 'static,
{
    assert_eq!(T::ros_type(), e.ros_type);
    let value: T = serde_json::from_value(e.value.clone())
        .map_err(|err| format!("the JSON value does not fit the struct: {err}"))?;
    let ours = to_payload(&value).map_err(|err| format!("encode: {err}"))?;
    if ours != e.bytes {
        let at = ours
            .iter()
            .zip(&e.bytes)
            .position(|(a, b)| a != b)
            .unwrap_or(ours.len().min(e.bytes.len()));
        return Err(format!(
            "bytes differ at offset {at} (ours {} bytes, rosbags {} bytes)\n ours:    {:02x?}\n rosbags: {:02x?}",
            ours.len(),
            e.bytes.len(),
            &ours[at.saturating_sub(4)..(at + 12).min(ours.len())],
            &e.bytes[at.saturating_sub(4)..(at + 12).min(e.bytes.len())],
        ));
    }
    let back: T = from_payload(&e.bytes).map_err(|err| format!("decode: {err}"))?;
    if back != value {
        return Err(format!("decoded {back:?}\n   != {value:?}"));
    }
    Ok(())
}

/// Dispatches an entry to its Rust type; `None` for a type the gateway does not define.
fn check_entry(e: &Entry) -> Option<Result<(), String>> {
    macro_rules! types {
        ($($t:ty),* $(,)?) => {
            $( if e.ros_type == <$t>::ros_type() { return Some(check::<$t>(e)); } )*
        };
    }
    types!(
        bi::Time,
        bi::Duration,
        std_::Header,
        std_::Empty,
        std_::ColorRGBA,
        geo::Point,
        geo::Vector3,
        geo::Quaternion,
        geo::Pose,
        geo::PoseStamped,
        geo::PoseWithCovariance,
        geo::PoseWithCovarianceStamped,
        geo::Twist,
        geo::TwistStamped,
        geo::TwistWithCovariance,
        sen::LaserScan,
        sen::Image,
        sen::CompressedImage,
        nav::Odometry,
        vis::UVCoordinate,
        vis::MeshFile,
        vis::Marker,
        vis::MarkerArray,
        uid::UUID,
        act::GoalInfo,
        act::GoalStatus,
        act::GoalStatusArray,
        act::CancelGoalRequest,
        act::CancelGoalResponse,
        nav2::NavigateToPoseGoal,
        nav2::NavigateToPoseFeedback,
    );
    if e.ros_type == "nav2_msgs/action/NavigateToPose_Result" {
        return Some(match e.distro {
            Distro::Humble => check::<humble::NavigateToPoseResult>(e),
            Distro::Jazzy => check::<jazzy::NavigateToPoseResult>(e),
        });
    }
    None
}

#[test]
fn every_type_matches_rosbags_for_both_distros() {
    let entries = entries();
    let mut failures = Vec::new();
    let mut seen = BTreeSet::new();
    for e in entries.iter().filter(|e| !e.action_wrapper) {
        match check_entry(e) {
            Some(Ok(())) => {}
            Some(Err(why)) => failures.push(format!("{} {}: {why}", e.distro, e.ros_type)),
            None => failures.push(format!("{} {}: no Rust type", e.distro, e.ros_type)),
        }
        seen.insert((e.distro, e.ros_type.clone()));
    }
    // 32 types, each for both distros.
    for d in Distro::ALL {
        let n = seen.iter().filter(|(sd, _)| *sd == d).count();
        assert_eq!(n, 32, "{d}: {n} fixtures");
    }
    assert!(
        failures.is_empty(),
        "{} of {} fixtures failed:\n{}",
        failures.len(),
        entries.len(),
        failures.join("\n")
    );
}

#[test]
fn the_distros_differ_only_in_the_nav2_result_and_what_carries_it() {
    let entries = entries();
    let get = |d: Distro, t: &str| {
        entries
            .iter()
            .find(|e| e.distro == d && e.ros_type == t)
            .map(|e| e.bytes.clone())
    };
    for e in entries.iter().filter(|e| e.distro == Distro::Jazzy) {
        let humble = get(Distro::Humble, &e.ros_type).expect("humble has every jazzy type");
        if e.ros_type == "nav2_msgs/action/NavigateToPose_Result" {
            assert_ne!(humble, e.bytes);
            // Humble: the encapsulation header and std_msgs/Empty's one byte.
            assert_eq!(humble, [0, 1, 0, 0, 0]);
        } else if e.ros_type == "nav2_msgs/action/NavigateToPose_GetResult_Response" {
            assert_ne!(humble, e.bytes);
            // Humble: the header, the status (ABORTED) and the empty result's byte.
            assert_eq!(humble, [0, 1, 0, 0, 6, 0]);
        } else {
            assert_eq!(humble, e.bytes, "{}", e.ros_type);
        }
    }
}

/// Bytes of a ros2-client struct built from the fixture's JSON value, and the fixture
/// decoded and encoded again (these structs have no `PartialEq`).
fn check_wrapper<T: Serialize + DeserializeOwned + 'static>(e: &Entry) -> Result<(), String> {
    let value: T = serde_json::from_value(e.value.clone())
        .map_err(|err| format!("the JSON value does not fit the struct: {err}"))?;
    let ours = to_payload(&value).map_err(|err| format!("encode: {err}"))?;
    if ours != e.bytes {
        return Err(format!(
            "bytes differ:\n ours:    {ours:02x?}\n rosbags: {:02x?}",
            e.bytes
        ));
    }
    let back: T = from_payload(&e.bytes).map_err(|err| format!("decode: {err}"))?;
    let again = to_payload(&back).map_err(|err| format!("re-encode: {err}"))?;
    if again != e.bytes {
        return Err("decoding and encoding again changes the bytes".into());
    }
    Ok(())
}

/// What goes to and comes from Nav2: ros2-client's action structs around the gateway's
/// NavigateToPose types, per distro (the result inside GetResult differs).
#[test]
fn ros2_client_action_structs_match_rosbags() {
    use ros2_client::action::{
        FeedbackMessage, GetResultRequest, GetResultResponse, SendGoalRequest, SendGoalResponse,
    };
    let entries = entries();
    let mut failures = Vec::new();
    let mut checked = 0;
    for e in entries.iter().filter(|e| e.action_wrapper) {
        let name = e.ros_type.strip_prefix("nav2_msgs/action/NavigateToPose_");
        let r = match (name, e.distro) {
            (Some("SendGoal_Request"), _) => {
                check_wrapper::<SendGoalRequest<nav2::NavigateToPoseGoal>>(e)
            }
            (Some("SendGoal_Response"), _) => check_wrapper::<SendGoalResponse>(e),
            (Some("GetResult_Request"), _) => check_wrapper::<GetResultRequest>(e),
            (Some("GetResult_Response"), Distro::Humble) => {
                check_wrapper::<GetResultResponse<humble::NavigateToPoseResult>>(e)
            }
            (Some("GetResult_Response"), Distro::Jazzy) => {
                check_wrapper::<GetResultResponse<jazzy::NavigateToPoseResult>>(e)
            }
            (Some("FeedbackMessage"), _) => {
                check_wrapper::<FeedbackMessage<nav2::NavigateToPoseFeedback>>(e)
            }
            _ => Err("no Rust type".into()),
        };
        if let Err(why) = r {
            failures.push(format!("{} {}: {why}", e.distro, e.ros_type));
        }
        checked += 1;
    }
    assert_eq!(checked, 10, "5 action structs for each distro");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

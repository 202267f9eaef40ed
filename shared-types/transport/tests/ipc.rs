//! Round trips through real iceoryx2 services, each test under its own prefix.

use std::time::Duration;

use aifnav_messages::{CmdVel, PanoramaHeader, PixelEncoding, StampChain};
use aifnav_messages::{ServiceNames, Topic};
use aifnav_transport::{Bus, waitset};

fn unique_prefix(tag: &str) -> ServiceNames {
    ServiceNames::new(&format!("aifnav_test_{tag}_{}/", std::process::id())).unwrap()
}

#[test]
fn fixed_size_message_round_trip_with_wakeup() {
    let names = unique_prefix("cmd");
    let bus = Bus::new(names, "ipc_test").unwrap();
    let sub = bus.subscriber::<CmdVel>(Topic::CmdVel).unwrap();
    let publ = bus.publisher::<CmdVel>(Topic::CmdVel).unwrap();
    publ.send(CmdVel::new(StampChain::ingest(42, 1_000), 0.25, -0.5))
        .unwrap();
    // The waitset wakes on the notification.
    let ws = waitset().unwrap();
    let guard = ws.attach_notification(sub.listener()).unwrap();
    let mut got = Vec::new();
    ws.wait_and_process_once_with_timeout(
        |id| {
            if id.has_event_from(&guard) {
                sub.drain(|m| got.push(m)).unwrap();
            }
            iceoryx2::prelude::CallbackProgression::Stop
        },
        Duration::from_secs(2),
    )
    .unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].linear, 0.25);
    assert_eq!(got[0].angular, -0.5);
    assert_eq!(got[0].stamps.sensor_ns, 42);
}

#[test]
fn panorama_slice_travels_with_its_header() {
    let names = unique_prefix("pano");
    let bus = Bus::new(names, "ipc_test_pano").unwrap();
    let sub = bus.panorama_subscriber().unwrap();
    let publ = bus.panorama_publisher(64 * 16 * 3).unwrap();
    let h = PanoramaHeader::new(
        StampChain::ingest(7, 1_000),
        0.5,
        64,
        16,
        PixelEncoding::Rgb8,
    )
    .unwrap();
    publ.send_with(h, 64 * 16 * 3, |buf| {
        for (i, b) in buf.iter_mut().enumerate() {
            b.write((i % 251) as u8);
        }
    })
    .unwrap();
    // A larger panorama than the initial maximum still goes through.
    let big = PanoramaHeader::new(
        StampChain::ingest(8, 1_000),
        0.0,
        512,
        128,
        PixelEncoding::Rgb8,
    )
    .unwrap();
    publ.send_with(big, 512 * 128 * 3, |buf| {
        buf.write_copy_of_slice(&vec![9; buf.len()]);
    })
    .unwrap();
    let mut seen = Vec::new();
    sub.drain(|hdr, px| seen.push((*hdr, px.len(), px[100], px[px.len() - 1])))
        .unwrap();
    assert_eq!(seen.len(), 2);
    assert_eq!(seen[0].0.width, 64);
    assert_eq!(seen[0].1, 64 * 16 * 3);
    assert_eq!(seen[0].2, 100);
    assert_eq!(seen[1].1, 512 * 128 * 3);
    assert_eq!(seen[1].3, 9);
}

#[test]
fn a_loan_written_in_place_goes_out_with_the_header_given_at_the_send() {
    let names = unique_prefix("loan");
    let bus = Bus::new(names, "ipc_test_loan").unwrap();
    let sub = bus.panorama_subscriber().unwrap();
    let publ = bus.panorama_publisher(8 * 4 * 3).unwrap();
    let header = |sensor_ns| {
        PanoramaHeader::new(
            StampChain::ingest(sensor_ns, sensor_ns),
            0.0,
            8,
            4,
            PixelEncoding::Rgb8,
        )
        .unwrap()
    };
    // A loan dropped unsent sends nothing.
    drop(publ.loan(8 * 4 * 3).unwrap());
    let mut loan = publ.loan(8 * 4 * 3).unwrap();
    for (i, b) in loan.payload_mut().iter_mut().enumerate() {
        b.write(i as u8);
    }
    // Stamped after the bytes were written.
    loan.send(header(11)).unwrap();
    let mut seen = Vec::new();
    sub.drain(|hdr, px| seen.push((hdr.stamps.sensor_ns, px.to_vec())))
        .unwrap();
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].0, 11);
    assert_eq!(seen[0].1, (0..96u8).collect::<Vec<_>>());
}

#[test]
fn map_records_travel_with_their_header() {
    use aifnav_messages::{CognitiveMap, MapEdge, MapState, MapStateStatus};
    let names = unique_prefix("map");
    let bus = Bus::new(names, "ipc_test_map").unwrap();
    let sub = bus.map_subscriber().unwrap();
    let publ = bus.map_publisher().unwrap();
    let mut map = CognitiveMap {
        step: 3,
        believed: Some(0),
        total_states: 2,
        total_edges: 1,
        edge_floor: 0.1,
        states: vec![
            MapState::new(0, MapStateStatus::Visited, Some(0), 0.0, 0.5),
            MapState::new(1, MapStateStatus::Imagined, None, 1.0, 0.5),
        ],
        edges: vec![MapEdge::new(0, 1, 0.5)],
        ..CognitiveMap::default()
    };
    publ.send_map(&map).unwrap();
    let first = map.clone();
    map.step = 4;
    map.states.truncate(1);
    map.edges.clear();
    publ.send_map(&map).unwrap();
    let mut seen = Vec::new();
    sub.drain(|h, bytes| seen.push(CognitiveMap::decode(h, bytes)))
        .unwrap();
    assert_eq!(seen, vec![Ok(first), Ok(map)]);
}

#[test]
fn longest_prefix_makes_valid_service_names() {
    let long = ServiceNames::new(&"x".repeat(ServiceNames::MAX_PREFIX_LEN - 1)).unwrap();
    for t in Topic::ALL {
        assert!(iceoryx2::prelude::ServiceName::new(&long.event(t)).is_ok());
        assert!(iceoryx2::prelude::ServiceName::new(&long.data(t)).is_ok());
    }
}

#[test]
fn goal_requests_are_answered_by_the_server_in_its_waitset() {
    use aifnav_messages::{GoalCommand, GoalReply, GoalRequest, GoalStatus};
    let names = unique_prefix("goal");
    let server_names = names.clone();
    let server = std::thread::spawn(move || {
        let bus = Bus::new(server_names, "ipc_test_goal_server").unwrap();
        let server = bus.goal_server().unwrap();
        let ws = waitset().unwrap();
        let guard = ws.attach_notification(server.listener()).unwrap();
        let mut seen = Vec::new();
        // Blocks in the waitset: a request wakes it through the event service.
        while seen.len() < 2 {
            ws.wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        server
                            .serve(|r| {
                                seen.push(*r);
                                match r.command() {
                                    Ok(GoalCommand::Pose) => GoalReply::accepted(seen.len() as u64),
                                    _ => GoalReply::rejected(0, "only poses here"),
                                }
                            })
                            .unwrap();
                    }
                    iceoryx2::prelude::CallbackProgression::Stop
                },
                Duration::from_secs(10),
            )
            .unwrap();
        }
        seen
    });
    let bus = Bus::new(names, "ipc_test_goal_client").unwrap();
    let client = bus.goal_client().unwrap();
    assert!(client.wait_for_server(Duration::from_secs(10)));
    let reply = client
        .request(&GoalRequest::pose(1.5, -2.0, 0.4), Duration::from_secs(10))
        .unwrap();
    assert_eq!(reply.status().unwrap(), GoalStatus::Accepted);
    assert_eq!(reply.step, 1);
    let reply = client
        .request(&GoalRequest::clear(), Duration::from_secs(10))
        .unwrap();
    assert_eq!(reply.status().unwrap(), GoalStatus::Rejected);
    assert_eq!(reply.reason(), "only poses here");
    let seen = server.join().unwrap();
    assert_eq!(seen[0], GoalRequest::pose(1.5, -2.0, 0.4));
    assert_eq!(seen[1].command().unwrap(), GoalCommand::Clear);
}

#[test]
fn a_goal_request_without_a_server_fails_at_once() {
    let bus = Bus::new(unique_prefix("goal_none"), "ipc_test_goal_none").unwrap();
    let client = bus.goal_client().unwrap();
    assert!(!client.has_server());
    let err = client
        .request(
            &aifnav_messages::GoalRequest::clear(),
            Duration::from_secs(5),
        )
        .unwrap_err();
    assert!(
        matches!(err, aifnav_transport::GoalRequestError::NoServer { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("aifnav_test_goal_none"), "{err}");
}

//! Where the gateway's time goes on a panorama, step by step, without DDS or iceoryx2:
//! the CDR decoding of a `sensor_msgs/Image` (as ros2-client's subscription decodes it),
//! the checks and the plan, and the flip into a buffer not initialised yet (as into a
//! shared-memory loan), beside a plain copy of the pixels. A profiling aid, not a benchmark of record (`aifnav bench dds`
//! is): it prints p50 / p99 / max of each step over `N` rounds (default 500).
//!
//!     cargo run --release -p aifnav-gateway --example image_path [-- N]

use std::mem::MaybeUninit;
use std::time::Instant;

use aifnav_gateway::core::panorama::{CameraRig, RigConfig};
use aifnav_gateway::ros::cdr::{from_payload, to_payload};
use aifnav_gateway::ros::msg::builtin_interfaces::Time;
use aifnav_gateway::ros::msg::sensor_msgs::Image;
use aifnav_gateway::ros::msg::std_msgs::Header;

const W: u32 = 1024;
const H: u32 = 341;

fn stats(name: &str, mut ns: Vec<u64>) {
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    println!(
        "{name:<40} p50 {:>7.1} µs  p99 {:>7.1} µs  max {:>7.1} µs",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    let image = Image {
        header: Header {
            stamp: Time { sec: 1, nanosec: 0 },
            frame_id: "camera".into(),
        },
        height: H,
        width: W,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: W * 3,
        data: (0..(W * 3 * H) as usize).map(|i| (i % 251) as u8).collect(),
    };
    let payload = to_payload(&image).expect("encode");
    let rig = CameraRig::new(&RigConfig::panoramic(0.0, W, H)).expect("rig");
    let mut out: Vec<MaybeUninit<u8>> = vec![MaybeUninit::new(0); image.data.len()];
    let (mut decode, mut plan, mut write, mut copy) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        let t0 = Instant::now();
        let img: Image = from_payload(&payload).expect("decode");
        let t1 = Instant::now();
        let p = rig.plan(&[&img], 0.0, 2).expect("plan");
        let t2 = Instant::now();
        rig.write(&p, &[&img], &mut out[..]).expect("write");
        let t3 = Instant::now();
        std::hint::black_box(&out);
        out.write_copy_of_slice(&img.data);
        let t4 = Instant::now();
        std::hint::black_box(&out);
        copy.push((t4 - t3).as_nanos() as u64);
        drop(img);
        decode.push((t1 - t0).as_nanos() as u64);
        plan.push((t2 - t1).as_nanos() as u64);
        write.push((t3 - t2).as_nanos() as u64);
    }
    println!(
        "{rounds} rounds, a {W} x {H} rgb8 image ({} B of CDR)",
        payload.len()
    );
    stats("CDR decode (ros2-client's adapter)", decode);
    stats("checks and plan", plan);
    stats("flip into an uninitialised buffer", write);
    stats("(a plain copy of the pixels, for scale)", copy);
}

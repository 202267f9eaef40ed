//! Times the cognitive map message of a checkpoint's model (what inference builds once
//! a `[map] publish_period_s` after a step): 20 maps, the median and the fastest.
//! `cargo run --release -p aifnav-inference --example map_time -- FILE`
use aifnav_inference::adapter::InferenceNode;
use aifnav_inference::map_message::map_message;
use aifnav_messages::{Belief, MapHeader};

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: map_time CHECKPOINT"))?;
    let node = InferenceNode::load_checkpoint(std::path::Path::new(&path))?;
    let m = node.model();
    let mut belief = Belief::default();
    if let Some((s, p)) = m.belief().argmax() {
        belief.set_top([(s, p as f32)]);
    }
    let mut times = Vec::new();
    let mut sent = (0, 0);
    for _ in 0..20 {
        let t = std::time::Instant::now();
        let map = map_message(
            m,
            &belief,
            0.05,
            MapHeader::MAX_STATES,
            MapHeader::MAX_EDGES,
        );
        times.push(t.elapsed());
        sent = (map.states.len(), map.edges.len());
    }
    times.sort();
    println!(
        "{} states: map of {} states and {} edges in {:?} (median of 20), {:?} (fastest)",
        m.n_states(),
        sent.0,
        sent.1,
        times[10],
        times[0]
    );
    Ok(())
}

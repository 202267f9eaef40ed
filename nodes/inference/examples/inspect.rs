//! Prints a checkpoint's map: states, edges, belief, the exploration verdict and the
//! last plan. `cargo run --release -p aifnav-inference --example inspect -- FILE`
use aifnav_inference::adapter::InferenceNode;

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: inspect CHECKPOINT"))?;
    let node = InferenceNode::load_checkpoint(std::path::Path::new(&path))?;
    let m = node.model();
    println!(
        "states {} visited {} obs {} mode {:?} pose {:?}",
        m.n_states(),
        m.n_visited(),
        m.n_observations(),
        m.mode(),
        m.pose()
    );
    for s in 0..m.n_states() as u32 {
        let p = m.state_pose(s);
        print!(
            "s{s} ({:.2},{:.2}) {:?} obs {:?}:",
            p[0],
            p[1],
            m.state_status(s),
            m.state_observation(s)
        );
        m.for_each_edge(s, |k, to, pr| {
            if pr > 0.02 {
                print!(" h{k}->s{to}:{pr:.2}")
            }
        });
        println!();
    }
    println!("belief {:?}", m.belief().entries());
    println!("status {:?}", m.exploration_status());
    for c in m.last_plan() {
        println!("plan {c:?}");
    }
    Ok(())
}

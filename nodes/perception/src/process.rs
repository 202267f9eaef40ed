//! The perception process loop: [`PerceptionNode`] behind iceoryx2. Blocks on panorama
//! and belief wake-ups (scans and odometry are read as they come, each validated, the
//! last few kept in [`CaptureInputs`]); publishes one observation per panorama, after
//! journaling the views it names ([`crate::store`]). A goal picture
//! ([`Topic::GoalImage`]) is matched to a view (journaled if new) and sent to inference
//! as a view goal through the goal service.

use aifnav_messages::Topic;
use aifnav_messages::{Belief, GoalRequest, Observation, Odom, Scan};
use aifnav_transport::{Bus, Flow, GoalClient, PanoramaSub, Pub, run_loop, waitset};
use clap::Parser;

use crate::adapter::{CaptureInputs, PerceptionNode};
use crate::store::ViewStore;

/// How long the node waits for inference to answer a goal request.
const GOAL_REQUEST_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// Command line of the perception node.
#[derive(Debug, Parser)]
#[command(name = "aifnav-perception", version, about = "aifnav perception node")]
pub struct Args {
    #[command(flatten)]
    pub stack: aifnav_runtime::StackArgs,
    /// View journal (see `aifnav_perception::store`): loaded at start if it exists, so
    /// view ids go on from where they were; every new view is appended and synced before
    /// the observation naming it is published. The full views then live on disk, read
    /// back through a cache of the profile's `[perception] view_cache` views; only their
    /// descriptors and positions stay in memory. Without it views live in memory only.
    #[arg(long)]
    pub views: Option<std::path::PathBuf>,
}

/// Parses `argv` (program name first) and runs the node until SIGINT/SIGTERM.
pub fn main_with_args<I, T>(argv: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run(Args::parse_from(argv))
}

/// Runs the node until SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (names, profile) = args.stack.resolve()?;
    let mut node = PerceptionNode::new(&profile)?;
    let mut store = open_views(&args, &profile, &mut node)?;
    let bus = Bus::new(names, "perception")?;
    let pano_sub = bus.panorama_subscriber()?;
    let scan_sub = bus.subscriber::<Scan>(Topic::Scan)?;
    let odom_sub = bus.subscriber::<Odom>(Topic::Odom)?;
    let belief_sub = bus.subscriber::<Belief>(Topic::Belief)?;
    let obs_pub = bus.publisher::<Observation>(Topic::Observation)?;
    let goal_image_sub = bus.goal_image_subscriber()?;
    let goal_client = bus.goal_client()?;
    let ws = waitset()?;
    let goal_image_guard = ws.attach_notification(goal_image_sub.listener())?;
    let pano_guard = ws.attach_notification(pano_sub.listener())?;
    let belief_guard = ws.attach_notification(belief_sub.listener())?;
    // Scans and odometry are read as they come (each one validated, the last good one
    // kept), so a bad message is always noticed even if no panorama follows it.
    let scan_guard = ws.attach_notification(scan_sub.listener())?;
    let odom_guard = ws.attach_notification(odom_sub.listener())?;
    let mut manager = aifnav_runtime::readiness::ServiceManager::from_env("perception");
    tracing::info!(pid = std::process::id(), prefix = %args.stack.prefix, robot = %profile.name, "perception node ready");
    let mut inputs = CaptureInputs::default();
    let exit = run_loop(
        &ws,
        &mut manager,
        "matching views",
        |wake| -> anyhow::Result<Flow> {
            let pano = wake.from(&pano_guard);
            if wake.from(&belief_guard) {
                let _ = belief_sub.drain(|b| node.on_belief(&b));
            }
            if wake.from(&scan_guard) || pano {
                let _ = scan_sub.drain(|s| match s.validate() {
                    Ok(()) => inputs.push_scan(s),
                    Err(e) => node.reject(&format!("scan: {e}")),
                });
            }
            if wake.from(&odom_guard) || pano {
                let _ = odom_sub.drain(|o| match o.validate() {
                    Ok(()) => inputs.push_odom(o),
                    Err(e) => node.reject(&format!("odom: {e}")),
                });
            }
            if wake.from(&goal_image_guard) {
                take_goal_images(&goal_image_sub, &goal_client, &mut node, store.as_mut())?;
            }
            if !pano {
                return Ok(Flow::Continue);
            }
            take_panoramas(&pano_sub, &inputs, &mut node, store.as_mut(), &obs_pub)?;
            Ok(Flow::Continue)
        },
    )?;
    let s = node.stats();
    tracing::info!(
        ?exit,
        observations = s.observations,
        views = node.views(),
        rejected = s.rejected,
        "perception node stopped"
    );
    Ok(())
}

/// The view store, its journal loaded into the node's memory, when `--views` names one.
fn open_views(
    args: &Args,
    profile: &aifnav_config::RobotProfile,
    node: &mut PerceptionNode,
) -> anyhow::Result<Option<ViewStore>> {
    Ok(match &args.views {
        Some(path) => {
            let cache = profile.perception.view_cache as usize;
            let (store, dropped) = ViewStore::open_on_disk(path, cache, node.memory_mut())?;
            if let Some(d) = dropped {
                tracing::warn!("view journal: torn or corrupt tail not loaded: {d}");
            }
            tracing::info!(path = %path.display(), views = node.views(), "view journal loaded");
            Some(store)
        }
        None => None,
    })
}

/// Turns the pending panoramas into observations (each with the scan and odometry of its
/// capture tick), journals their new views, then publishes the observations.
fn take_panoramas(
    pano_sub: &PanoramaSub,
    inputs: &CaptureInputs,
    node: &mut PerceptionNode,
    store: Option<&mut ViewStore>,
    obs_pub: &Pub<Observation>,
) -> anyhow::Result<()> {
    let mut pending = Vec::new();
    pano_sub.drain(|h, px| {
        // The scan and odometry of the capture tick (see `CaptureInputs`).
        let Some((s, o)) = inputs.at(h.stamps.sensor_ns) else {
            tracing::warn!("panorama before any scan and odometry: skipped");
            return;
        };
        match node.on_panorama(h, px, s, o, aifnav_runtime::now_ns()) {
            Ok(obs) => pending.push(obs),
            Err(e) => tracing::warn!("{e}"),
        }
    })?;
    // Persist before anyone sees an id: every view an observation names is on
    // disk before the observation is published (the recovery point).
    let changes = node.take_view_changes();
    if let Some(store) = store {
        for c in &changes {
            store.append(c, node.memory_mut())?;
        }
    }
    // The observation hop is stamped when it is published, after the match and the
    // journal (the adapter stamps when its processing starts), so that perception's hop
    // (ingest → observation) holds perception's work and inference's hop only its own.
    for mut obs in pending {
        obs.stamps = obs.stamps.observed(aifnav_runtime::now_ns());
        obs_pub.send(obs)?;
    }
    Ok(())
}

/// Matches the pending goal images, journals their views, then asks inference (the goal
/// service) to take each one as the goal.
fn take_goal_images(
    goal_image_sub: &PanoramaSub,
    goal_client: &GoalClient,
    node: &mut PerceptionNode,
    store: Option<&mut ViewStore>,
) -> anyhow::Result<()> {
    let mut goals = Vec::new();
    goal_image_sub.drain(|h, px| match node.on_goal_image(h, px) {
        Ok(m) => goals.push(m),
        Err(e) => tracing::warn!("goal image: {e}"),
    })?;
    // Journaled before inference hears of the id.
    if let Some(store) = store {
        for c in &node.take_view_changes() {
            store.append(c, node.memory_mut())?;
        }
    }
    for m in goals {
        tracing::info!(view = m.id, new = m.is_new, similarity = ?m.similarity, "goal image matched");
        match goal_client.request(&GoalRequest::view(m.id), GOAL_REQUEST_TIMEOUT) {
            Ok(r) => {
                tracing::info!(view = m.id, reply = ?r.status(), "goal sent to inference")
            }
            Err(e) => tracing::warn!(
                view = m.id,
                "goal image: the goal service refused or did not answer: {e}"
            ),
        }
    }
    Ok(())
}

//! What every node binary does around its logic: init rosrust, read and echo parameters
//! (exiting with a clear message when they are invalid; `~max_message_bytes` is every node's),
//! then spin.

use terrain_ros::params::{ParamError, ParamSpec, Params, RosParams};
use terrain_ros::reconfigure::Tuning;
use terrain_ros::reconfigure_server::ReconfigureServer;

/// How new parameters reach a running node's logic (live tuning; see [`tune`]).
pub type Retune<P> = Box<dyn Fn(P) + Send + Sync>;

/// The [`Retune`] of a node kept behind a mutex: `set` stores the new parameters in it; the next
/// message the node handles uses them.
pub fn retune_by<N: Send + 'static, P: 'static>(
    node: &std::sync::Arc<std::sync::Mutex<N>>,
    set: fn(&mut N, P),
) -> Retune<P> {
    let node = node.clone();
    Box::new(move |p| set(&mut node.lock().unwrap_or_else(std::sync::PoisonError::into_inner), p))
}

/// The default of every node's `~max_message_bytes` [bytes]: 256 MiB holds a 1920x1080 cloud of
/// 32-byte points four times over; the wire decoder refuses a frame beyond it before allocating.
pub const DEFAULT_MAX_MESSAGE_BYTES: i64 = 256 << 20;

/// Reads every node's `~max_message_bytes` and has rosrust's subscribers refuse larger messages.
pub fn limit_message_bytes(params: &mut Params) {
    let max_message_bytes = params.i64(
        "max_message_bytes",
        DEFAULT_MAX_MESSAGE_BYTES,
        "largest message any subscriber accepts [bytes]; a larger one is skipped unread and logged",
        (1024, 1_000_000_000),
    );
    rosrust::set_max_message_bytes(max_message_bytes as usize);
}

/// Initialises the node, reads its parameters with `read`, logs them, and returns them with
/// every parameter as declared and read (for [`tune`]). Invalid parameters are logged as one
/// error listing every problem, and the process exits 2: a node must not run on a
/// configuration its operator did not mean.
pub fn start_declared<P>(node: &str, read: impl FnOnce(&mut Params) -> P) -> (P, Vec<ParamSpec>) {
    terrain_core::allocator::keep_freed_buffers();
    rosrust::init(node);
    let mut params = Params::new(&RosParams);
    limit_message_bytes(&mut params);
    let value = read(&mut params);
    let specs = params.specs().to_vec();
    match params.finish() {
        Ok(echo) => {
            rosrust::ros_info!("{} starting with parameters:\n  {}", rosrust::name(), echo.join("\n  "));
            (value, specs)
        }
        Err(ParamError(errors)) => refuse_to_start(&errors),
    }
}

/// Logs every parameter problem as one error and exits 2: a node must not run on a
/// configuration its operator did not mean.
pub fn refuse_to_start(errors: &[String]) -> ! {
    rosrust::ros_err!("{}: invalid parameters, not starting:\n  {}", rosrust::name(), errors.join("\n  "));
    // Give rosout a moment to carry the message before the process goes.
    std::thread::sleep(std::time::Duration::from_millis(500));
    std::process::exit(2);
}

/// Calls `tick` with ROS time every few milliseconds until shutdown (the motor's fixed-rate
/// commands). The waits are on the wall clock: under sim time a finished bag stops the clock,
/// and a ROS-time sleep would then never return to see the shutdown (roslaunch's Ctrl-C),
/// leaving the node running.
pub fn tick_until_shutdown(mut tick: impl FnMut(rosrust::Time)) {
    while rosrust::is_ok() {
        tick(rosrust::now());
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Serves live tuning (dynamic_reconfigure: `rosrun dynamic_reconfigure dynparam set`,
/// rqt_reconfigure) of the parameters named `tunable`, each change validated by `read` as at
/// start-up and handed to `retune`. Keep the server alive while the node runs. A server that
/// cannot start is logged and the process exits 1, as for any wiring failure.
pub fn tune<P: 'static>(
    read: fn(&mut Params) -> P,
    specs: &[ParamSpec],
    tunable: &[&str],
    retune: Retune<P>,
) -> ReconfigureServer {
    tune_in("~", read, specs, tunable, retune)
}

/// [`tune`] under the namespace `ns` (`~terrain_costmap/`, a stage of the one-process node).
pub fn tune_in<P: 'static>(
    ns: &str,
    read: fn(&mut Params) -> P,
    specs: &[ParamSpec],
    tunable: &[&str],
    retune: Retune<P>,
) -> ReconfigureServer {
    let server = Tuning::new(Box::new(read), specs, tunable)
        .and_then(|t| terrain_ros::reconfigure_server::serve_in(ns, t, retune).map_err(|e| e.to_string()));
    let server = wired(&rosrust::name(), server.map_err(|e| format!("live tuning cannot start: {e}")));
    rosrust::ros_info!("tunable while running (dynamic_reconfigure, {ns}): {}", tunable.join(", "));
    server
}

/// The whole `main` of node `N`'s binary: its parameters read, validated and echoed (invalid
/// ones: logged, exit 2), the node wired on ROS (a failure: logged, exit 1), its tunable
/// parameters served over dynamic_reconfigure, then spun, or ticked on ROS time for a node
/// that acts on a clock.
pub fn node_main<N: crate::node::Node>() {
    let (params, specs) = start_declared(N::NAME, N::read);
    let running = wired(N::NAME, N::start(&terrain_ros::RosBus, params));
    let _alive = running.subscriptions;
    let _tuning = running.retune.map(|retune| tune(N::read, &specs, &N::tunable(), retune));
    match running.tick {
        Some(tick) => tick_until_shutdown(tick),
        None => rosrust::spin(),
    }
}

/// What wiring returned, or (logged) exit 1: a node that cannot wire itself must not linger.
pub fn wired<S, E: std::fmt::Display>(node: &str, wiring: Result<S, E>) -> S {
    wiring.unwrap_or_else(|e| {
        rosrust::ros_err!("{node}: {e}");
        std::thread::sleep(std::time::Duration::from_millis(500));
        std::process::exit(1);
    })
}

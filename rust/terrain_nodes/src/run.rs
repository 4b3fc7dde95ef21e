//! What every node binary does around its logic: init rosrust, read and echo parameters
//! (exiting with a clear message when they are invalid; `~max_message_bytes` is every node's),
//! then spin.

use terrain_ros::params::{ParamError, Params, RosParams};

/// The default of every node's `~max_message_bytes` [bytes]: 256 MiB holds a 1920x1080 cloud of
/// 32-byte points four times over; the wire decoder refuses a frame beyond it before allocating.
pub const DEFAULT_MAX_MESSAGE_BYTES: i64 = 256 << 20;

/// Initialises the node, reads its parameters with `read`, logs them, and returns them.
/// Invalid parameters are logged as one error listing every problem, and the process exits 2:
/// a node must not run on a configuration its operator did not mean.
pub fn start<P>(node: &str, read: impl FnOnce(&mut Params) -> P) -> P {
    rosrust::init(node);
    let mut params = Params::new(&RosParams);
    let max_message_bytes = params.i64("max_message_bytes", DEFAULT_MAX_MESSAGE_BYTES, "largest message any subscriber accepts [bytes]; a larger one is skipped unread and logged", (1024, 1_000_000_000));
    rosrust::set_max_message_bytes(max_message_bytes as usize);
    let value = read(&mut params);
    match params.finish() {
        Ok(echo) => {
            rosrust::ros_info!("{} starting with parameters:\n  {}", rosrust::name(), echo.join("\n  "));
            value
        }
        Err(ParamError(errors)) => {
            rosrust::ros_err!("{}: invalid parameters, not starting:\n  {}", rosrust::name(), errors.join("\n  "));
            // Give rosout a moment to carry the message before the process goes.
            std::thread::sleep(std::time::Duration::from_millis(500));
            std::process::exit(2);
        }
    }
}

/// A node's whole `main`: start (init, parameters), wire the logic to a real master with
/// `wire`, and spin. A wiring failure (a topic that cannot be advertised, a model that cannot be
/// loaded) is logged and the process exits 1.
pub fn serve<P, S, E: std::fmt::Display>(node: &str, read: impl FnOnce(&mut Params) -> P, wire: impl FnOnce(&terrain_ros::RosBus, P) -> Result<S, E>) {
    let params = start(node, read);
    let _alive = match wire(&terrain_ros::RosBus, params) {
        Ok(s) => s,
        Err(e) => {
            rosrust::ros_err!("{node}: {e}");
            std::thread::sleep(std::time::Duration::from_millis(500));
            std::process::exit(1);
        }
    };
    rosrust::spin();
}

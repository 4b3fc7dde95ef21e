//! The contract every node honours ([`Node`]: its name, parameters, tunables and how it
//! starts), and what it hands back once wired ([`Running`]). A node's binary is
//! `run::node_main::<TheNode>()`; the one process and the offline run start the same nodes as
//! stages, from the graph's one table (`crate::graph`).

use crate::run::Retune;
use terrain_ros::params::Params;
use terrain_ros::{Bus, Subscription};

/// A node as it runs: what must stay alive, how new values of its tunable parameters reach
/// it, and what it does on the clock.
pub struct Running<P> {
    pub subscriptions: Vec<Subscription>,
    /// Live tuning (dynamic_reconfigure) of its [`Node::tunable`] parameters; none when it has none.
    pub retune: Option<Retune<P>>,
    /// Called every few milliseconds with ROS time (the motor's fixed-rate commands).
    pub tick: Option<Box<dyn FnMut(rosrust::Time) + Send>>,
}

impl<P> Running<P> {
    /// A node that only reacts to messages.
    pub fn reacting(subscriptions: Vec<Subscription>) -> Self {
        Running { subscriptions, retune: None, tick: None }
    }

    /// A node that reacts to messages and takes new values of its tunable parameters.
    pub fn tunable(subscriptions: Vec<Subscription>, retune: Retune<P>) -> Self {
        Running { subscriptions, retune: Some(retune), tick: None }
    }
}

/// One kind of node.
pub trait Node: 'static {
    /// Its name: its binary, its `<node name>` in `launch/graph.launch`, its stage (and
    /// parameter scope) in the one process.
    const NAME: &'static str;
    /// The parameters it reads once at start-up.
    type Params: Clone + Send + 'static;
    /// The parameters it lets change while it runs (dynamic_reconfigure), by `~name`; none
    /// unless it says.
    fn tunable() -> Vec<&'static str> {
        Vec::new()
    }
    /// Declares and reads its parameters (defaults, units, ranges, docs), every problem kept
    /// in `p` for one report.
    fn read(p: &mut Params) -> Self::Params;
    /// Wires it to `bus`.
    fn start<B: Bus>(bus: &B, params: Self::Params) -> Result<Running<Self::Params>, String>;
}

//! ROS 1 glue for terrain_nav, kept thin: the algorithm crates never see a ROS type.
//!
//! - [`msgs`]: the message types (generated from Debian's `.msg` files);
//! - [`bus`]: the small publish/subscribe trait node logic is written against, with a rosrust
//!   implementation ([`RosBus`]) and an in-memory one ([`MemoryBus`]) for tests without a master;
//! - [`params`]: declared, validated, echoed ROS parameters;
//! - [`convert`]: message ↔ `terrain_core` conversions;
//! - [`names`]: ROS name resolution for nodes sharing one bus in one process, and
//!   [`InProcessBus`], the bus they share (frames by reference, the world through a real master);
//! - [`reconfigure`], [`reconfigure_server`]: live tuning of parameters (dynamic_reconfigure);
//! - [`sense`]: sense checks of well-formed messages (a camera pair that is no camera pair).

pub mod bus;
mod in_process;
mod memory_bus;
pub mod msg_convert;
pub mod msgs;
pub mod names;
pub mod params;
pub mod queue;
pub mod reconfigure;
pub mod reconfigure_server;
mod rosbus;
pub mod sense;
pub mod tf;

pub use bus::{Bus, BusError, Publisher, Subscription};
pub use in_process::InProcessBus;
pub use memory_bus::MemoryBus;
pub use queue::Dropped;
pub use rosbus::RosBus;
pub use rosrust::Message;

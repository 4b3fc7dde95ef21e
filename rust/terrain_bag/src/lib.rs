//! ROS bag v2.0, written and read without a ROS installation.
//!
//! The simulator writes its bags with [`BagWriter`]; the replay harness reads what `rosbag record`
//! captured with [`BagReader`]. Message types are described by [`MsgSpec`] (the `.msg` text of a
//! type and of everything it uses), from which the md5 sum and the full definition that ROS puts in
//! every connection header are computed exactly as `genmsg` does.
//!
//! Format reference: <http://wiki.ros.org/Bags/Format/2.0>.

mod msgspec;
mod reader;
mod record;
mod writer;

pub use msgspec::{MsgSpec, MsgSpecError};
pub use reader::{BagMessage, BagReader, Connection};
pub use writer::BagWriter;

/// A ROS time stamp: seconds and nanoseconds since the epoch (or since start, for sim time).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_secs_f64(t: f64) -> Self {
        let sec = t.floor();
        let mut nsec = ((t - sec) * 1e9).round() as u64;
        let mut sec = sec as u64;
        if nsec >= 1_000_000_000 {
            sec += 1;
            nsec -= 1_000_000_000;
        }
        Time { sec: sec as u32, nsec: nsec as u32 }
    }
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nsec as f64 * 1e-9
    }
    pub(crate) fn to_le_bytes(self) -> [u8; 8] {
        let mut b = [0u8; 8];
        b[..4].copy_from_slice(&self.sec.to_le_bytes());
        b[4..].copy_from_slice(&self.nsec.to_le_bytes());
        b
    }
    pub(crate) fn from_le_bytes(b: &[u8]) -> Option<Self> {
        if b.len() != 8 {
            return None;
        }
        Some(Time {
            sec: u32::from_le_bytes(b[..4].try_into().ok()?),
            nsec: u32::from_le_bytes(b[4..].try_into().ok()?),
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("bag i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("not a ROS bag v2.0 file (magic line is {0:?})")]
    BadMagic(String),
    #[error("malformed bag: {0}")]
    Malformed(String),
    #[error("chunk compression {0:?} is not supported (only uncompressed bags; use `rosbag decompress`)")]
    Compression(String),
    #[error("unknown connection id {0}")]
    UnknownConnection(u32),
}

//! Stereo monitor: watches the stereo point cloud and reports on `/diagnostics` and a latched
//! `~status` how much of the image has depth and how far it reaches. Malformed clouds are
//! reported as errors; the node keeps running.

use crate::report::{kv, LogOnChange, Reporter};
use terrain_geometry::{CloudStats, StereoHealth};
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::depths_from_msg;
use terrain_ros::msgs::diagnostic_msgs::DiagnosticStatus;
use terrain_ros::msgs::sensor_msgs::PointCloud2;
use terrain_ros::params::Params;
use terrain_ros::{Bus, BusError, Subscription};

pub use crate::report::{TOPIC_DIAGNOSTICS, TOPIC_STATUS};

/// The name of its `/diagnostics` entry, one per input it judged (what `replay_bench` and the
/// main job count frames by).
pub const DIAGNOSTIC: &str = "terrain_nav: stereo";
/// Input: the stereo cloud (remap to e.g. `/stereo/points2`).
pub const TOPIC_CLOUD: &str = "points2";

#[derive(Debug, Clone, PartialEq)]
pub struct MonitorParams {
    pub max_depth_m: f64,
    pub min_valid_fraction: f64,
}

impl MonitorParams {
    pub fn read(p: &mut Params) -> Self {
        MonitorParams {
            max_depth_m: p.f64("max_depth_m", 15.0, "points farther than this are ignored [m]", (0.1, 1000.0)),
            min_valid_fraction: p.f64(
                "min_valid_fraction",
                0.2,
                "fraction of pixels with depth below which stereo is reported WARN [0..1]",
                (0.0, 1.0),
            ),
        }
    }
}

struct Monitor {
    params: MonitorParams,
    reporter: Reporter,
    /// A stream of malformed clouds is logged once per kind of fault.
    malformed: LogOnChange,
}

impl Monitor {
    fn on_cloud<B: Bus>(&mut self, bus: &B, msg: &PointCloud2) {
        let (level, message, values) = match depths_from_msg(msg) {
            Err(e) => {
                self.malformed.log(bus, Level::Error, format!("dropping malformed cloud: {e}"));
                (DiagnosticStatus::ERROR, format!("malformed cloud: {e}"), vec![])
            }
            Ok(depths) => {
                let stats = CloudStats::compute(depths.z_m, depths.organized, self.params.max_depth_m as f32);
                let values = match &stats {
                    Some(s) => vec![
                        kv("points", s.points),
                        kv("valid_fraction", s.valid_fraction.map_or("n/a".into(), |f| format!("{f:.3}"))),
                        kv("depth_p05_m", format!("{:.2}", s.depth_p05_m)),
                        kv("depth_median_m", format!("{:.2}", s.depth_median_m)),
                        kv("depth_p95_m", format!("{:.2}", s.depth_p95_m)),
                    ],
                    None => vec![kv("points", 0)],
                };
                match CloudStats::health(stats.as_ref(), self.params.min_valid_fraction) {
                    StereoHealth::Empty => {
                        (DiagnosticStatus::WARN, format!("no points within {} m", self.params.max_depth_m), values)
                    }
                    StereoHealth::Sparse { valid_fraction, min_valid_fraction } => (
                        DiagnosticStatus::WARN,
                        format!(
                            "only {:.0}% of pixels have depth (minimum {:.0}%)",
                            valid_fraction * 100.0,
                            min_valid_fraction * 100.0
                        ),
                        values,
                    ),
                    StereoHealth::Ok => {
                        let s = stats.expect("Ok health has stats");
                        let coverage = s.valid_fraction.map_or(format!("{} points", s.points), |f| {
                            format!("{:.0}% of pixels have depth", f * 100.0)
                        });
                        (
                            DiagnosticStatus::OK,
                            format!(
                                "{coverage}, median {:.1} m ({:.1}-{:.1} m)",
                                s.depth_median_m, s.depth_p05_m, s.depth_p95_m
                            ),
                            values,
                        )
                    }
                }
            }
        };
        self.reporter.report(bus, msg.header.stamp, &msg.header.frame_id, level, &message, values);
    }
}

/// Wires the monitor to `bus`; keep the returned subscription alive while the node runs.
pub fn start<B: Bus>(bus: &B, params: MonitorParams) -> Result<Subscription, BusError> {
    let monitor = Monitor { params, reporter: Reporter::new(bus, DIAGNOSTIC)?, malformed: LogOnChange::default() };
    let (b, monitor) = (bus.clone(), std::sync::Mutex::new(monitor));
    // Read in place: in one process the ground fit reads the same cloud.
    bus.subscribe_ref(TOPIC_CLOUD, 2, move |msg: &PointCloud2| {
        crate::guard::call(&monitor, &b, "a cloud", |m| m.on_cloud(&b, msg))
    })
}

/// The node's contract ([`crate::node::Node`]): what its binary, the one process and the
/// offline run start.
pub struct StereoMonitor;

impl crate::node::Node for StereoMonitor {
    const NAME: &'static str = "stereo_monitor";
    type Params = MonitorParams;
    fn read(p: &mut terrain_ros::params::Params) -> MonitorParams {
        MonitorParams::read(p)
    }
    fn start<B: Bus>(bus: &B, params: MonitorParams) -> Result<crate::node::Running<MonitorParams>, String> {
        use crate::node::Running;
        start(bus, params).map(|s| Running::reacting(vec![s])).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use terrain_ros::msgs::diagnostic_msgs::DiagnosticArray;
    use terrain_ros::msgs::sensor_msgs::PointField;
    use terrain_ros::msgs::std_msgs::String as RosString;
    use terrain_ros::MemoryBus;

    fn organized(w: u32, h: u32, depth: impl Fn(u32, u32) -> f32) -> PointCloud2 {
        let mut data = Vec::new();
        for v in 0..h {
            for u in 0..w {
                for x in [0.0, 0.0, depth(u, v)] {
                    data.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
        let f = |name: &str, offset| PointField { name: name.into(), offset, datatype: PointField::FLOAT32, count: 1 };
        PointCloud2 {
            width: w,
            height: h,
            point_step: 12,
            row_step: 12 * w,
            fields: vec![f("x", 0), f("y", 4), f("z", 8)],
            data,
            ..Default::default()
        }
    }

    fn run(clouds: Vec<PointCloud2>) -> (MemoryBus, Vec<DiagnosticArray>, Vec<String>) {
        let bus = MemoryBus::new();
        let unset = std::collections::HashMap::new();
        let mut p = Params::new(&unset);
        let params = MonitorParams::read(&mut p);
        let _sub = start(&bus, params).unwrap();
        for c in clouds {
            bus.inject(TOPIC_CLOUD, c);
        }
        bus.spin();
        let diags = bus.published::<DiagnosticArray>(TOPIC_DIAGNOSTICS);
        let status = bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect();
        (bus, diags, status)
    }

    #[test]
    fn reports_coverage_and_depth() {
        // Left half has depth 2 m, right half none (NaN).
        let (_, diags, status) = run(vec![organized(10, 4, |u, _| if u < 5 { 2.0 } else { f32::NAN })]);
        let s = &diags[0].status[0];
        assert_eq!(s.level, DiagnosticStatus::OK);
        assert_eq!(s.message, "50% of pixels have depth, median 2.0 m (2.0-2.0 m)");
        assert_eq!(status, ["OK: 50% of pixels have depth, median 2.0 m (2.0-2.0 m)"]);
    }

    #[test]
    fn sparse_then_malformed_keeps_running() {
        let mut bad = organized(4, 4, |_, _| 1.0);
        bad.data.truncate(10);
        let sparse = organized(10, 10, |u, v| if u == 0 && v == 0 { 3.0 } else { f32::NAN });
        let good = organized(4, 4, |_, _| 1.0);
        let (bus, diags, status) = run(vec![sparse, bad, good]);
        let levels: Vec<_> = diags.iter().map(|d| d.status[0].level).collect();
        assert_eq!(levels, [DiagnosticStatus::WARN, DiagnosticStatus::ERROR, DiagnosticStatus::OK]);
        assert!(status[0].starts_with("WARN: only 1% of pixels have depth"), "{status:?}");
        assert!(status[1].starts_with("ERROR: malformed cloud: PointCloud2 data is 10 bytes"), "{status:?}");
        assert!(bus.logs().iter().any(|(l, t)| *l == Level::Error && t.contains("dropping malformed cloud")));
    }
}

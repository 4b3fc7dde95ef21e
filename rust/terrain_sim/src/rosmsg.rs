//! ROS 1 serialization of the messages the simulator writes (little-endian; strings and
//! variable arrays carry a u32 length; fixed arrays do not), and their specs for the bag.

use nalgebra::{Isometry3, Vector3};
use terrain_bag::{MsgSpec, Time};
use terrain_core::StereoCamera;

macro_rules! msg_text {
    ($($name:literal),*) => { &[$(($name, include_str!(concat!("../msg/", $name, ".msg")))),*] };
}

const TEXTS: &[(&str, &str)] = msg_text!(
    "std_msgs/Header",
    "sensor_msgs/Image",
    "sensor_msgs/CameraInfo",
    "sensor_msgs/RegionOfInterest",
    "tf2_msgs/TFMessage",
    "geometry_msgs/TransformStamped",
    "geometry_msgs/Transform",
    "geometry_msgs/Vector3",
    "geometry_msgs/Quaternion",
    "nav_msgs/Odometry",
    "geometry_msgs/PoseWithCovariance",
    "geometry_msgs/Pose",
    "geometry_msgs/Point",
    "geometry_msgs/TwistWithCovariance",
    "geometry_msgs/Twist"
);

/// The spec (md5 sum, full definition) of one of the embedded message types.
pub fn spec(name: &str) -> MsgSpec {
    MsgSpec::new(name, TEXTS).expect("embedded .msg files are complete")
}

#[derive(Default)]
struct Enc(Vec<u8>);

impl Enc {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(&mut self, v: &[f64]) -> &mut Self {
        v.iter().for_each(|&x| {
            self.f64(x);
        });
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    fn header(&mut self, seq: u32, stamp: Time, frame_id: &str) -> &mut Self {
        self.u32(seq).u32(stamp.sec).u32(stamp.nsec).string(frame_id)
    }
    fn pose(&mut self, iso: &Isometry3<f64>) -> &mut Self {
        let t = iso.translation.vector;
        let q = iso.rotation.coords; // (x, y, z, w)
        self.f64s(&[t.x, t.y, t.z, q.x, q.y, q.z, q.w])
    }
}

/// `sensor_msgs/Image` with `rgb8` pixels.
pub fn image_rgb8(seq: u32, stamp: Time, frame_id: &str, width: u32, height: u32, rgb: &[u8]) -> Vec<u8> {
    let mut e = Enc::default();
    e.header(seq, stamp, frame_id).u32(height).u32(width).string("rgb8").u8(0).u32(width * 3).bytes(rgb);
    e.0
}

/// `sensor_msgs/CameraInfo` of a rectified camera (no distortion, R = I).
pub fn camera_info(seq: u32, stamp: Time, frame_id: &str, stereo: &StereoCamera, right: bool) -> Vec<u8> {
    let c = &stereo.left;
    let mut e = Enc::default();
    e.header(seq, stamp, frame_id).u32(c.height).u32(c.width).string("plumb_bob");
    e.u32(5).f64s(&[0.0; 5]);
    e.f64s(&c.k()).f64s(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]).f64s(&stereo.projection(right));
    e.u32(0).u32(0); // binning
    e.u32(0).u32(0).u32(0).u32(0).u8(0); // roi: full image, no rectification region
    e.0
}

/// One `geometry_msgs/TransformStamped`: `parent_from_child` maps child coordinates to parent.
pub struct Tf<'a> {
    pub parent: &'a str,
    pub child: &'a str,
    pub parent_from_child: Isometry3<f64>,
}

/// `tf2_msgs/TFMessage`.
pub fn tf_message(stamp: Time, transforms: &[Tf]) -> Vec<u8> {
    let mut e = Enc::default();
    e.u32(transforms.len() as u32);
    for tf in transforms {
        e.header(0, stamp, tf.parent).string(tf.child).pose(&tf.parent_from_child);
    }
    e.0
}

/// `nav_msgs/Odometry`: pose in `frame_id`, twist in `child_frame_id` (the robot's own frame).
pub fn odometry(
    seq: u32,
    stamp: Time,
    frame_id: &str,
    child_frame_id: &str,
    pose: &Isometry3<f64>,
    linear: Vector3<f64>,
    angular: Vector3<f64>,
) -> Vec<u8> {
    let mut cov = [0.0; 36];
    for i in 0..6 {
        cov[i * 7] = 1e-4;
    }
    let mut e = Enc::default();
    e.header(seq, stamp, frame_id).string(child_frame_id).pose(pose).f64s(&cov);
    e.f64s(&[linear.x, linear.y, linear.z, angular.x, angular.y, angular.z]).f64s(&cov);
    e.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// md5 sums as `rosmsg md5` prints them (ROS Noetic / Debian 12); they never change.
    #[test]
    fn md5_sums_match_ros() {
        for (name, md5) in [
            ("std_msgs/Header", "2176decaecbce78abc3b96ef049fabed"),
            ("sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743"),
            ("sensor_msgs/CameraInfo", "c9a58c1b0b154e0e6da7578cb991d214"),
            ("tf2_msgs/TFMessage", "94810edda583a504dfda3829e70d7eec"),
            ("nav_msgs/Odometry", "cd5e73d190d741a2f92e81eda573aca7"),
        ] {
            assert_eq!(spec(name).md5sum(), md5, "{name}");
        }
    }

    #[test]
    fn full_definition_lists_every_dependency_once() {
        let d = spec("nav_msgs/Odometry").full_definition().to_string();
        for dep in
            ["std_msgs/Header", "geometry_msgs/PoseWithCovariance", "geometry_msgs/Quaternion", "geometry_msgs/Vector3"]
        {
            assert_eq!(d.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
        }
    }
}

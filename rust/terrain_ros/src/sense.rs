//! Sense checks at the door: a message can be well-formed and still make no sense (a camera
//! whose focal length is NaN, a principal point outside its image, a right camera rectified to
//! another model than the left). Each kind of message is checked here, in one place, and a node
//! refuses what fails with the reason these give, instead of computing a wrong answer from it.

use crate::msgs::sensor_msgs::CameraInfo;

/// A stereo baseline outside this range is no stereo head a robot carries [m].
pub const BASELINE_RANGE_M: (f64, f64) = (0.001, 10.0);

/// Why `info` is no camera model for rectified images, if it is not (what a node that
/// projects through P needs, as `image_geometry` does): its size not zero, K, P, R and D finite,
/// P's focal lengths positive and its principal point inside the image. An all-zero K is ROS's
/// "uncalibrated" and passes here; [`camera_info_problem`] wants K too.
pub fn projection_problem(info: &CameraInfo) -> Option<String> {
    if info.width == 0 || info.height == 0 {
        return Some(format!("size {}x{}", info.width, info.height));
    }
    let finite = |name: &str, v: &[f64]| -> Option<String> {
        v.iter().position(|x| !x.is_finite()).map(|i| format!("{name}[{i}] = {} is not a number", v[i]))
    };
    finite("K", &info.K)
        .or_else(|| finite("P", &info.P))
        .or_else(|| finite("R", &info.R))
        .or_else(|| finite("D", &info.D))
        .or_else(|| intrinsics_problem(info, "P", info.P[0], info.P[5], info.P[2], info.P[6]))
}

/// Why `info` is no camera (as a node that rectifies raw images uses it), if it is not:
/// [`projection_problem`]'s checks, and K's focal lengths positive and principal point inside.
pub fn camera_info_problem(info: &CameraInfo) -> Option<String> {
    projection_problem(info).or_else(|| intrinsics_problem(info, "K", info.K[0], info.K[4], info.K[2], info.K[5]))
}

fn intrinsics_problem(info: &CameraInfo, name: &str, fx: f64, fy: f64, cx: f64, cy: f64) -> Option<String> {
    let (w, h) = (info.width as f64, info.height as f64);
    if !(fx > 0.0 && fy > 0.0) {
        return Some(format!("{name}'s focal lengths {fx}, {fy} are not positive"));
    }
    if !((0.0..=w).contains(&cx) && (0.0..=h).contains(&cy)) {
        return Some(format!(
            "{name}'s principal point ({cx}, {cy}) is outside the {}x{} image",
            info.width, info.height
        ));
    }
    None
}

/// Why `left` and `right` are not one rectified stereo pair, if they are not: each a camera,
/// the same size, rectified to the same model (P's focal lengths and principal point), and the
/// right one's baseline −P[3]/P[0] of a plausible size ([`BASELINE_RANGE_M`]), on the right.
pub fn stereo_pair_problem(left: &CameraInfo, right: &CameraInfo) -> Option<String> {
    if let Some(p) = camera_info_problem(left) {
        return Some(format!("left camera_info: {p}"));
    }
    if let Some(p) = camera_info_problem(right) {
        return Some(format!("right camera_info: {p}"));
    }
    if (left.width, left.height) != (right.width, right.height) {
        return Some(format!(
            "left camera_info is {}x{}, the right {}x{}",
            left.width, left.height, right.width, right.height
        ));
    }
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0);
    for (i, what) in [(0, "fx"), (5, "fy"), (2, "cx"), (6, "cy")] {
        if !same(left.P[i], right.P[i]) {
            return Some(format!(
                "the pair is not rectified to one camera: P's {what} is {} on the left, {} on the right",
                left.P[i], right.P[i]
            ));
        }
    }
    baseline_problem(right)
}

/// Why a right camera's `P` gives no plausible stereo baseline −P[3]/P[0] ([`BASELINE_RANGE_M`]),
/// if it does not (a node that needs only f·B, as the ground fit's noise model, checks this and
/// [`projection_problem`]).
pub fn baseline_problem(right: &CameraInfo) -> Option<String> {
    let baseline_m = -right.P[3] / right.P[0];
    let (lo, hi) = BASELINE_RANGE_M;
    if !(lo..=hi).contains(&baseline_m) {
        return Some(format!(
            "right camera_info has no plausible baseline: −P[3]/P[0] = {baseline_m} m (P[3] = {}), not {lo}..{hi} m",
            right.P[3]
        ));
    }
    None
}

/// Why a message's stamp makes no sense, if it does not: 0 is no time (a driver that never set
/// it; an output would have to invent one), and with a running clock (`now_s` > 0; sim time
/// before `/clock` is 0) a stamp more than `tolerance_s` from it is from another run or none.
pub fn stamp_problem(stamp_s: f64, now_s: f64, tolerance_s: f64) -> Option<String> {
    if stamp_s == 0.0 {
        return Some(STAMPED_ZERO.into());
    }
    let off = stamp_s - now_s;
    if now_s > 0.0 && off.abs() > tolerance_s {
        let side = if off > 0.0 { "ahead of" } else { "behind" };
        return Some(format!(
            "stamped {stamp_s:.3} s, {:.1} s {side} the clock ({now_s:.3} s; more than {tolerance_s} s)",
            off.abs()
        ));
    }
    None
}

/// Why a camera frame's stamp makes no sense, if it does not: stamped 0, it has no time to
/// look tf up at, to pair it with its other parts, or to stamp what is made of it.
pub fn frame_stamp_problem(stamp: rosrust::Time) -> Option<String> {
    (stamp.sec == 0 && stamp.nsec == 0).then(|| STAMPED_ZERO.to_string())
}

const STAMPED_ZERO: &str = "stamped 0: no time (is the driver setting header.stamp?)";

#[cfg(test)]
mod tests {
    use super::*;

    fn info(right: bool) -> CameraInfo {
        let mut i = CameraInfo { width: 640, height: 480, ..Default::default() };
        i.K = [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0];
        i.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        i.P = [500.0, 0.0, 320.0, if right { -60.0 } else { 0.0 }, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        i.D = vec![0.0; 5];
        i
    }

    #[test]
    fn a_good_pair_passes_and_each_kind_of_nonsense_is_named() {
        assert_eq!(stereo_pair_problem(&info(false), &info(true)), None);
        type Spoil = Box<dyn Fn(&mut CameraInfo, &mut CameraInfo)>;
        let cases: Vec<(&str, Spoil)> = vec![
            ("K[0] = NaN is not a number", Box::new(|l, _| l.K[0] = f64::NAN)),
            ("right camera_info: K[4] = NaN", Box::new(|_, r| r.K[4] = f64::NAN)),
            ("P[5] = inf is not a number", Box::new(|_, r| r.P[5] = f64::INFINITY)),
            ("P[2] = NaN is not a number", Box::new(|_, r| r.P[2] = f64::NAN)),
            ("principal point (900, 240) is outside", Box::new(|l, _| l.K[2] = 900.0)),
            ("focal lengths -500, 500 are not positive", Box::new(|l, _| l.P[0] = -500.0)),
            ("left camera_info is 640x480, the right 480x640", Box::new(|_, r| (r.width, r.height) = (480, 640))),
            ("P's fx is 500 on the left, 100 on the right", Box::new(|_, r| (r.P[0], r.K[0]) = (100.0, 100.0))),
            ("no plausible baseline", Box::new(|_, r| r.P[3] = -1e308)),
            ("no plausible baseline", Box::new(|_, r| r.P[3] = -1e-300)),
            ("no plausible baseline", Box::new(|_, r| r.P[3] = -6.3e9)),
            ("no plausible baseline", Box::new(|_, r| r.P[3] = 60.0)),
            ("size 0x480", Box::new(|l, _| l.width = 0)),
            ("K's focal lengths 0, 0 are not positive", Box::new(|l, _| l.K = [0.0; 9])),
        ];
        for (want, spoil) in cases {
            let (mut l, mut r) = (info(false), info(true));
            spoil(&mut l, &mut r);
            let why = stereo_pair_problem(&l, &r).unwrap_or_else(|| panic!("accepted: {want}"));
            assert!(why.contains(want), "{why:?} does not say {want:?}");
        }
    }

    #[test]
    fn a_projection_wants_p_sound_and_everything_finite_but_not_k() {
        let good = info(false);
        assert_eq!(projection_problem(&good), None);
        // ROS's "uncalibrated" K (all zeros) with a sound P: still a model to project through.
        assert_eq!(projection_problem(&CameraInfo { K: [0.0; 9], ..good.clone() }), None);
        let mut nan_k = good.clone();
        nan_k.K[0] = f64::NAN;
        assert_eq!(projection_problem(&nan_k).as_deref(), Some("K[0] = NaN is not a number"));
        let mut outside = good;
        outside.P[6] = 481.0;
        assert!(projection_problem(&outside).unwrap().contains("P's principal point (320, 481) is outside"));
    }

    #[test]
    fn stamps_of_no_time_or_far_from_the_clock_are_named() {
        assert!(stamp_problem(0.0, 100.0, 1.0).unwrap().starts_with("stamped 0"));
        assert!(stamp_problem(0.0, 0.0, 1.0).is_some(), "0 is no time, clock or not");
        assert_eq!(stamp_problem(99.5, 100.0, 1.0), None);
        assert_eq!(stamp_problem(5.0, 0.0, 1.0), None, "no clock yet: nothing to judge by");
        let behind = stamp_problem(1.0, 1.7e9, 1.0).unwrap();
        assert!(behind.contains("behind the clock"), "{behind}");
        let ahead = stamp_problem(4294967295.0, 1.7e9, 1.0).unwrap();
        assert!(ahead.starts_with("stamped 4294967295.000 s, 2594967295.0 s ahead of the clock"), "{ahead}");
    }
}

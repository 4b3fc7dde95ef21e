//! Sense checks at the door: a message can be well-formed and still make no sense (a camera
//! whose focal length is NaN, a principal point outside its image, a right camera rectified to
//! another model than the left). Each kind of message is checked here, in one place, and a node
//! refuses what fails with the reason these give, instead of computing a wrong answer from it.

use crate::msgs::sensor_msgs::CameraInfo;

/// A stereo baseline outside this range is no stereo head a robot carries [m].
pub const BASELINE_RANGE_M: (f64, f64) = (0.001, 10.0);

/// Why `info` is no camera (as rectified images use it), if it is not: its size, intrinsics K
/// and projection P finite, focal lengths positive, principal points inside the image, R and D
/// finite.
pub fn camera_info_problem(info: &CameraInfo) -> Option<String> {
    let (w, h) = (info.width as f64, info.height as f64);
    if info.width == 0 || info.height == 0 {
        return Some(format!("size {}x{}", info.width, info.height));
    }
    let finite = |name: &str, v: &[f64]| -> Option<String> {
        v.iter().position(|x| !x.is_finite()).map(|i| format!("{name}[{i}] = {} is not a number", v[i]))
    };
    let not_finite = finite("K", &info.K)
        .or_else(|| finite("P", &info.P))
        .or_else(|| finite("R", &info.R))
        .or_else(|| finite("D", &info.D));
    if not_finite.is_some() {
        return not_finite;
    }
    for (name, fx, fy, cx, cy) in
        [("K", info.K[0], info.K[4], info.K[2], info.K[5]), ("P", info.P[0], info.P[5], info.P[2], info.P[6])]
    {
        if !(fx > 0.0 && fy > 0.0) {
            return Some(format!("{name}'s focal lengths {fx}, {fy} are not positive"));
        }
        if !((0.0..=w).contains(&cx) && (0.0..=h).contains(&cy)) {
            return Some(format!(
                "{name}'s principal point ({cx}, {cy}) is outside the {}x{} image",
                info.width, info.height
            ));
        }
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
        ];
        for (want, spoil) in cases {
            let (mut l, mut r) = (info(false), info(true));
            spoil(&mut l, &mut r);
            let why = stereo_pair_problem(&l, &r).unwrap_or_else(|| panic!("accepted: {want}"));
            assert!(why.contains(want), "{why:?} does not say {want:?}");
        }
    }
}

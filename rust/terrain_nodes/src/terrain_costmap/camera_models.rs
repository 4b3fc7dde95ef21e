//! Each classifier frame is projected through its own camera model: the camera_info of its
//! stamp, as `image_geometry` users pair them (message_filters' exact time), never "the latest
//! one" (#39: a hundred stray camera_infos with fx = 100 once moved 41 of 66 maps). A
//! camera_info that matches no frame is counted when it ages out; one that disagrees with the
//! model in use is counted and reported.

use std::collections::VecDeque;
use terrain_core::PinholeCamera;

/// Camera models kept for classifier frames still to come [messages]: ~2 s at 15 Hz, more than
/// the classifier's latency.
const KEPT: usize = 32;

struct Model {
    stamp: rosrust::Time,
    camera: PinholeCamera,
    /// A cloud or a classifier frame of this stamp came: the model belongs to a frame.
    matched: bool,
}

#[derive(Default)]
pub(super) struct CameraModels {
    recent: VecDeque<Model>,
    /// The model the last fused frame was projected through.
    in_use: Option<PinholeCamera>,
}

/// What a new camera model did besides being kept.
#[derive(Debug, PartialEq)]
pub(super) enum Arrival {
    /// One kept before it aged out with no frame of its stamp.
    Unmatched(rosrust::Time),
    /// It is not the model in use (a recalibration, or a stray publisher).
    Disagrees { in_use: PinholeCamera },
}

impl CameraModels {
    /// Keeps `camera` for the frame of `stamp`; says what that pushed out or revealed.
    pub(super) fn insert(&mut self, stamp: rosrust::Time, camera: PinholeCamera) -> Vec<Arrival> {
        let mut said = Vec::new();
        if let Some(in_use) = self.in_use.filter(|c| *c != camera) {
            said.push(Arrival::Disagrees { in_use });
        }
        let matched = self.recent.iter().any(|m| m.stamp == stamp && m.matched);
        self.recent.push_back(Model { stamp, camera, matched });
        while self.recent.len() > KEPT {
            let old = self.recent.pop_front().expect("over capacity");
            if !old.matched {
                said.push(Arrival::Unmatched(old.stamp));
            }
        }
        said
    }

    /// A cloud of `stamp` came: a camera model of that stamp belongs to a real frame.
    pub(super) fn frame_seen(&mut self, stamp: rosrust::Time) {
        self.recent.iter_mut().filter(|m| m.stamp == stamp).for_each(|m| m.matched = true);
    }

    /// The model of the classifier frame of `stamp`, whose images are `size` (width, height).
    pub(super) fn for_frame(&mut self, stamp: rosrust::Time, size: (u32, u32)) -> Result<PinholeCamera, String> {
        let Some(m) = self.recent.iter_mut().rev().find(|m| m.stamp == stamp) else {
            return Err(match self.recent.back() {
                None => "no camera_info yet".into(),
                Some(last) => format!(
                    "no camera_info of its stamp {:.3} s (the latest is of {:.3} s): each frame is \
                     projected through its own",
                    stamp.seconds(),
                    last.stamp.seconds()
                ),
            });
        };
        m.matched = true;
        let c = m.camera;
        if (c.width, c.height) != size {
            return Err(format!(
                "camera_info is {}x{} but the classifier's images are {}x{}",
                c.width, c.height, size.0, size.1
            ));
        }
        self.in_use = Some(c);
        Ok(c)
    }

    /// Forgets the models stamped `stamp` or later (of the last run of a bag played again).
    pub(super) fn keep_before(&mut self, stamp: rosrust::Time) {
        self.recent.retain(|m| m.stamp < stamp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: PinholeCamera = PinholeCamera { width: 320, height: 240, fx: 200.0, fy: 200.0, cx: 160.0, cy: 120.0 };

    fn t(s: i64) -> rosrust::Time {
        rosrust::Time::from_nanos(s * 100_000_000)
    }

    #[test]
    fn a_frame_takes_the_model_of_its_stamp_and_strays_are_counted() {
        let mut m = CameraModels::default();
        let size = (CAM.width, CAM.height);
        assert_eq!(m.for_frame(t(1), size).unwrap_err(), "no camera_info yet");
        assert!(m.insert(t(1), CAM).is_empty());
        let stray = PinholeCamera { fx: 100.0, fy: 100.0, ..CAM };
        // The stray comes after the frame's own: the frame still takes its own.
        assert!(m.insert(t(2), stray).is_empty(), "nothing in use yet");
        assert!(m.for_frame(t(1), (32, 24)).unwrap_err().contains("320x240 but the classifier's images are 32x24"));
        assert_eq!(m.for_frame(t(1), size), Ok(CAM));
        assert!(m
            .for_frame(t(3), size)
            .unwrap_err()
            .starts_with("no camera_info of its stamp 0.300 s (the latest is of 0.200 s)"));
        // Now one is in use: another model is said to disagree.
        assert_eq!(m.insert(t(4), stray), vec![Arrival::Disagrees { in_use: CAM }]);
        m.frame_seen(t(4));
        // Filling the window: the stray of t(2) ages out matched by no frame; t(4)'s was a frame's.
        let mut aged = Vec::new();
        for i in 5..5 + KEPT as i64 {
            aged.extend(m.insert(t(i), CAM));
        }
        assert_eq!(aged, vec![Arrival::Unmatched(t(2))]);
    }
}

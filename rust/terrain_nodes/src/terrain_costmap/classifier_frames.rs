//! The classifier's side of the cost map: its cost and confidence images of one stamp
//! gathered into a frame, checked, and fused into the grid at the stereo depth or on the ground
//! plane of that stamp.

use super::*;

/// The classifier's images of one stamp, as they arrive.
pub(super) struct ClassifierFrame {
    stamp: rosrust::Time,
    frame_id: String,
    size: (u32, u32),
    cost: Option<Vec<u8>>,
    confidence: Option<Vec<f32>>,
}

pub(super) enum Part {
    Cost(Vec<u8>),
    Confidence(Vec<f32>),
}

impl CostmapNode {
    pub(super) fn on_classifier_part<B: Bus>(
        &mut self,
        bus: &B,
        msg: &Image,
        part: fn(&Image) -> Result<Part, String>,
    ) {
        let part = match frame_stamp_problem(msg.header.stamp).map_or_else(|| part(msg), Err) {
            Ok(p) => p,
            Err(e) => {
                self.reporter.count("classifier_images_refused");
                return self.error(
                    bus,
                    &msg.header,
                    DiagnosticStatus::ERROR,
                    &format!("dropping classifier image: {e}"),
                );
            }
        };
        let (size, stamp) = ((msg.width, msg.height), msg.header.stamp);
        let f = self.classifier.entry(stamp, || ClassifierFrame {
            stamp,
            frame_id: msg.header.frame_id.clone(),
            size,
            cost: None,
            confidence: None,
        });
        if f.size != size {
            let what = format!("classifier images of one frame differ in size: {:?} and {:?}", f.size, size);
            self.classifier.take(stamp);
            return self.error(bus, &msg.header, DiagnosticStatus::ERROR, &what);
        }
        match part {
            Part::Cost(c) => f.cost = Some(c),
            Part::Confidence(c) => f.confidence = Some(c),
        }
        if f.cost.is_some() && f.confidence.is_some() {
            let f = self.classifier.take(stamp).expect("the frame just completed");
            self.keep_up.secondary_came(stamp);
            if let Some((_, old)) = self.labelled.insert(stamp, f) {
                self.reporter.count("classifier_frames_unmapped");
                self.error(bus, &Header { stamp: old.stamp, frame_id: old.frame_id, ..Default::default() }, DiagnosticStatus::WARN, &format!("classifier frame not mapped: no cloud of its stamp while {WAITING_CLASSIFIER_FRAMES} newer classifier frames came"));
            }
            self.advance(bus);
        }
    }

    /// Fuses `f`, or reports why not and returns the reason.
    pub(super) fn fuse_reporting<B: Bus>(&mut self, bus: &B, f: &ClassifierFrame) -> Option<String> {
        let e = self.fuse_classifier(f).err()?;
        self.reporter.count("classifier_frames_unmapped");
        let what = format!("classifier frame not mapped: {e}");
        let header = Header { stamp: f.stamp, frame_id: f.frame_id.clone(), ..Default::default() };
        self.error(bus, &header, DiagnosticStatus::WARN, &what);
        Some(e)
    }

    fn fuse_classifier(&mut self, f: &ClassifierFrame) -> Result<(), String> {
        let camera = self.cameras.for_frame(f.stamp, f.size)?;
        let t = f.stamp.seconds();
        let (_, plane) = self
            .planes
            .iter()
            .rev()
            .find(|(s, _)| *s <= f.stamp && t - s.seconds() <= PLANE_MAX_AGE_S)
            .ok_or("no ground plane at or shortly before its stamp")?;
        let (normal, d) = (plane.normal, plane.d);
        let odom_from_cam =
            self.tf.lookup(&self.params.odom_frame, &f.frame_id, t).map_err(|e| format!("stale or missing tf: {e}"))?;
        // Stereo depth per pixel from the same frame's cloud, where it came.
        let (w, h) = (camera.width as usize, camera.height as usize);
        let depth = self.clouds.get(f.stamp).map(|pts| {
            let mut depth = vec![f32::NAN; w * h];
            camera.pixels_of(pts, |i, u, v| {
                let (k, z) = (v * w + u, pts[i].z);
                if depth[k].is_nan() || depth[k] > z {
                    depth[k] = z;
                }
            });
            depth
        });
        let (step, range) = (self.params.vote_step_px, self.params.max_vote_range_m);
        // The map rolls with stereo frames only: an older classifier frame must not move it back.
        let grid = self.grid.as_mut().ok_or("no map yet: waiting for the first stereo frame")?;
        let place = Placement { camera: &camera, ground_normal: normal, ground_d: d, depth_m: depth.as_deref() };
        let (cost, conf) = (f.cost.as_ref().unwrap(), f.confidence.as_ref().unwrap());
        add_classifier_votes(grid, &odom_from_cam, &place, step, range, |u, v| {
            let k = v * w + u;
            match cost[k] {
                NO_COST_PIXEL => None,
                UNTAUGHT_COST_PIXEL => Some(ClassifierVote::untaught(conf[k])),
                c => Some(ClassifierVote::class(c, conf[k])),
            }
        });
        self.fused_frames += 1;
        Ok(())
    }
}

pub(super) fn cost_part(m: &Image) -> Result<Part, String> {
    let c = mono8_image(m).map_err(|e| e.to_string())?;
    match c.iter().find(|&&v| v > LETHAL as u8 && v != NO_COST_PIXEL && v != UNTAUGHT_COST_PIXEL) {
        Some(v) => Err(format!(
            "cost image holds {v}: expected 0..=100, {UNTAUGHT_COST_PIXEL} (untaught) or {NO_COST_PIXEL} (no cost)"
        )),
        None => Ok(Part::Cost(c)),
    }
}

pub(super) fn confidence_part(m: &Image) -> Result<Part, String> {
    f32_image(m).map(Part::Confidence).map_err(|e| e.to_string())
}

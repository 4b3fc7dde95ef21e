//! A small tf buffer for nodes on rosrust (which has no tf library): it keeps a few seconds of
//! `/tf` history per child frame and answers `target ← source` at a stamp, interpolating
//! between the two surrounding transforms, through any chain of frames. Bad transforms (NaN,
//! non-unit quaternions) are refused; lookups that would extrapolate or find no chain are errors
//! the node reports ("stale or missing tf") instead of guessing.

use crate::msgs::geometry_msgs::TransformStamped;
use crate::msgs::tf2_msgs::TFMessage;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    #[error("frame {0:?} is unknown to tf")]
    UnknownFrame(String),
    #[error("no tf chain connects {0:?} and {1:?}")]
    NoChain(String, String),
    #[error(
        "tf {parent} -> {child} has nothing within {tolerance_s} s of t = {stamp:.3} (have {first:.3} .. {last:.3})"
    )]
    Stale { parent: String, child: String, stamp: f64, first: f64, last: f64, tolerance_s: f64 },
    #[error("tf {parent} -> {child} is not a valid transform (NaN or zero quaternion)")]
    Invalid { parent: String, child: String },
    #[error("tf {parent:?} -> {child:?} would close a loop ({child:?} is already above {parent:?})")]
    Loop { parent: String, child: String },
    #[error("tf {parent:?} -> {child:?} does not join two named frames")]
    BadFrames { parent: String, child: String },
    #[error("tf {parent} -> {child} has not reached t = {stamp:.3} yet (newest {last:.3})")]
    NotYet { parent: String, child: String, stamp: f64, last: f64 },
    #[error("tf {parent} -> {child} stamped {stamp:.3} is ahead of the clock ({clock:.3}) by more than {AHEAD_OF_CLOCK_S} s: ignored")]
    AheadOfClock { parent: String, child: String, stamp: f64, clock: f64 },
    #[error("tf {parent} -> {child}: {count} transform(s) stamped from {stamp:.3}, far from its newest ({newest:.3}), ignored: time jumps only with the clock or {JUMP_CONFIRM} transforms in a row")]
    OutOfStep { parent: String, child: String, count: usize, stamp: f64, newest: f64 },
}

#[derive(Clone)]
struct Sample {
    stamp: f64,
    parent_from_child: Isometry3<f64>,
}

struct Edge {
    parent: String,
    history: Vec<Sample>,
    /// From `/tf_static`: valid at every time.
    fixed: bool,
    /// Transforms far from the newest, held until enough in a row say time really jumped.
    pending: Vec<Sample>,
}

pub struct TfBuffer {
    edges: HashMap<String, Edge>,
    /// History kept per edge [s].
    pub keep_s: f64,
    /// How far outside its history a lookup may reach (static transforms, slight lag) [s].
    pub tolerance_s: f64,
    /// How many times time jumped back (see [`JUMP_BACK_S`]).
    pub jumps_back: usize,
    /// The newest stamp of the edge that jumped back, before the jump [s]: what came before it
    /// by more than [`JUMP_BACK_S`] is of the new run.
    pub jumped_from_s: f64,
}

/// A transform stamped this much before the newest of the same edge means the clock went back
/// (a bag played again, `rosbag play --loop`): the dynamic history is cleared, as tf2 clears its
/// buffer on a jump back in time, instead of the new transforms being dropped as older than
/// what is kept. Judged per edge, so a publisher whose stamps lag others' (a localiser's
/// map → odom) is no jump [s].
pub const JUMP_BACK_S: f64 = 1.0;

/// A jump back by more than [`JUMP_BACK_S`] (or, with no clock to judge by, ahead by more than
/// [`JUMP_AHEAD_S`]) is taken once the clock went back too, or this many transforms of the
/// edge in a row agree on it: one stray message far in the past or future (#39: it cleared the
/// whole map) is ignored and reported.
pub const JUMP_CONFIRM: usize = 3;
/// A transform this far ahead of its edge's newest, with no clock, is held as a jump [s].
pub const JUMP_AHEAD_S: f64 = 10.0;
/// A transform stamped this far ahead of a running clock is from no time of this run [s].
pub const AHEAD_OF_CLOCK_S: f64 = 5.0;

/// The same conversion as `rosrust::Time::seconds`, which nodes use for message stamps: a
/// lookup at a message's stamp must hit the tf sample of that stamp exactly, not an ulp beside.
fn stamp_s(t: &rosrust::Time) -> f64 {
    t.seconds()
}

fn iso(t: &TransformStamped) -> Option<Isometry3<f64>> {
    let (v, q) = (&t.transform.translation, &t.transform.rotation);
    let q = Quaternion::new(q.w, q.x, q.y, q.z);
    let ok = [v.x, v.y, v.z].iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite()) && q.norm() > 1e-6;
    ok.then(|| Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), UnitQuaternion::from_quaternion(q)))
}

impl Default for TfBuffer {
    fn default() -> Self {
        TfBuffer { edges: HashMap::new(), keep_s: 10.0, tolerance_s: 0.2, jumps_back: 0, jumped_from_s: 0.0 }
    }
}

/// Drops the transforms held as a possible time jump (`pending`, not empty) and says so: they
/// were out of step with the edge's timeline and none of them was used.
fn let_go(pending: &mut Vec<Sample>, parent: &str, child: &str, newest: f64) -> TfError {
    let held = std::mem::take(pending);
    TfError::OutOfStep {
        parent: parent.to_string(),
        child: child.to_string(),
        count: held.len(),
        stamp: held[0].stamp,
        newest,
    }
}

impl TfBuffer {
    /// Adds every transform of a `/tf` message; returns the invalid ones (others still added).
    pub fn insert(&mut self, msg: &TFMessage) -> Vec<TfError> {
        self.insert_as(msg, false, 0.0)
    }

    /// As [`TfBuffer::insert`], judged by the node's clock `clock_s` [s] (0: none yet): a
    /// transform far ahead of it is ignored, and time jumps back only when the clock did too.
    pub fn insert_at(&mut self, msg: &TFMessage, clock_s: f64) -> Vec<TfError> {
        self.insert_as(msg, false, clock_s)
    }

    /// Adds a `/tf_static` message: transforms valid at every time.
    pub fn insert_static(&mut self, msg: &TFMessage) -> Vec<TfError> {
        self.insert_as(msg, true, 0.0)
    }

    /// Whether a dynamic transform of `child` stamped `stamp` goes in now, and whether it
    /// starts a new timeline (time jumped back: the dynamic history goes). A stray is held or
    /// refused, with its error.
    fn judge_time(
        &mut self,
        parent: &str,
        child: &str,
        sample: &Sample,
        clock_s: f64,
        errors: &mut Vec<TfError>,
    ) -> Option<(Vec<Sample>, bool)> {
        let stamp = sample.stamp;
        let (parent, child_s) = (parent.to_string(), child.to_string());
        if clock_s > 0.0 && stamp > clock_s + AHEAD_OF_CLOCK_S {
            errors.push(TfError::AheadOfClock { parent, child: child_s, stamp, clock: clock_s });
            return None;
        }
        let Some(e) = self.edges.get_mut(child).filter(|e| !e.fixed) else {
            return Some((vec![sample.clone()], false));
        };
        let Some(newest) = e.history.last().map(|s| s.stamp) else { return Some((vec![sample.clone()], false)) };
        let back = stamp < newest - JUMP_BACK_S;
        let off = back || (clock_s <= 0.0 && stamp > newest + JUMP_AHEAD_S);
        if !off {
            if !e.pending.is_empty() {
                errors.push(let_go(&mut e.pending, &parent, &child_s, newest));
            }
            return Some((vec![sample.clone()], false));
        }
        // Held until time has really jumped: the clock went back too (a bag played again with
        // --clock; its /clock may come a moment after its first transform), or enough
        // transforms in a row make one timeline.
        if e.pending.last().is_some_and(|p| (stamp - p.stamp).abs() > JUMP_BACK_S) {
            errors.push(let_go(&mut e.pending, &parent, &child_s, newest));
        }
        e.pending.push(sample.clone());
        let clock_went_back = back && clock_s > 0.0 && clock_s < newest - JUMP_BACK_S;
        let taken =
            (clock_went_back || e.pending.len() >= JUMP_CONFIRM).then(|| (std::mem::take(&mut e.pending), back));
        if taken.as_ref().is_some_and(|(_, back)| *back) {
            self.jumped_from_s = newest;
        }
        taken
    }

    fn insert_as(&mut self, msg: &TFMessage, fixed: bool, clock_s: f64) -> Vec<TfError> {
        let mut errors = Vec::new();
        for t in &msg.transforms {
            let (parent, child) = (
                t.header.frame_id.trim_start_matches('/').to_string(),
                t.child_frame_id.trim_start_matches('/').to_string(),
            );
            if parent.is_empty() || child.is_empty() || parent == child {
                errors.push(TfError::BadFrames { parent, child });
                continue;
            }
            let Some(p) = iso(t) else {
                errors.push(TfError::Invalid { parent, child });
                continue;
            };
            let stamp = stamp_s(&t.header.stamp);
            // A tree, as tf2 keeps: an edge that makes a frame its own ancestor is refused (a
            // static `base_link -> odom` beside the odometry's `odom -> base_link`, say)...
            let above = self.chain(&parent);
            if above.contains(&child) {
                // ...unless a moving edge of that loop is stale by this transform's clock: then
                // it goes and this one is taken. One stray `x -> odom` (a bad publisher, a
                // fuzzer) would otherwise refuse every odometry transform after it for good.
                match (!fixed && stamp > 0.0).then(|| self.stale_in_loop(&above, &child, stamp)).flatten() {
                    Some(stale) => {
                        self.edges.remove(&stale);
                    }
                    None => {
                        errors.push(TfError::Loop { parent, child });
                        continue;
                    }
                }
            }
            let sample = Sample { stamp, parent_from_child: p };
            // A zero stamp ("latest", some drivers' way with fixed joints) is no clock reading.
            let (samples, jumped_back) = if fixed || stamp <= 0.0 {
                (vec![sample], false)
            } else {
                match self.judge_time(&parent, &child, &sample, clock_s, &mut errors) {
                    Some(taken) => taken,
                    None => continue,
                }
            };
            if jumped_back {
                // Static transforms hold at every time: only the dynamic history goes.
                self.edges.retain(|_, e| e.fixed);
                self.jumps_back += 1;
            }
            let e = self.edges.entry(child).or_insert_with(|| Edge {
                parent: parent.clone(),
                history: Vec::new(),
                fixed,
                pending: Vec::new(),
            });
            e.parent = parent;
            if fixed {
                e.history.clear();
                e.pending.clear();
            }
            e.fixed = fixed;
            for sample in samples {
                let at = e.history.partition_point(|s| s.stamp < sample.stamp);
                e.history.insert(at, sample);
            }
            let newest = e.history.last().map_or(stamp, |s| s.stamp);
            e.history.retain(|s| s.stamp >= newest - self.keep_s);
        }
        errors
    }

    fn edge_at(&self, child: &str, stamp: f64) -> Result<Isometry3<f64>, TfError> {
        let e = &self.edges[child];
        let h = &e.history;
        if e.fixed {
            return Ok(h[h.len() - 1].parent_from_child);
        }
        let (first, last) = (h[0].stamp, h[h.len() - 1].stamp);
        let stale = || TfError::Stale {
            parent: e.parent.clone(),
            child: child.into(),
            stamp,
            first,
            last,
            tolerance_s: self.tolerance_s,
        };
        if stamp < first - self.tolerance_s || stamp > last + self.tolerance_s {
            return Err(stale());
        }
        let i = h.partition_point(|s| s.stamp <= stamp);
        Ok(match (i.checked_sub(1).map(|j| &h[j]), h.get(i)) {
            // A stamp tf has a sample for is answered with that sample, bit for bit, whether or
            // not a later one has arrived (slerp at 0 is not exactly its first end).
            (Some(a), _) if a.stamp == stamp => a.parent_from_child,
            (Some(a), Some(b)) if b.stamp > a.stamp => {
                let f = (stamp - a.stamp) / (b.stamp - a.stamp);
                let t = a.parent_from_child.translation.vector.lerp(&b.parent_from_child.translation.vector, f);
                let r = a.parent_from_child.rotation.slerp(&b.parent_from_child.rotation, f);
                Isometry3::from_parts(Translation3::from(t), r)
            }
            (Some(a), _) => a.parent_from_child,
            (None, Some(b)) => b.parent_from_child,
            (None, None) => return Err(stale()),
        })
    }

    /// Of the moving edges on `above` (a parent's chain) up to `child` (the loop an edge
    /// `parent -> child` would close), one with nothing within [`TfBuffer::keep_s`] of `stamp`
    /// [s], if any.
    fn stale_in_loop(&self, above: &[String], child: &str, stamp: f64) -> Option<String> {
        above
            .iter()
            .take_while(|f| *f != child)
            .find(|f| {
                self.edges
                    .get(f.as_str())
                    .is_some_and(|e| !e.fixed && e.history.iter().all(|s| (s.stamp - stamp).abs() > self.keep_s))
            })
            .cloned()
    }

    /// `frame ← root` chain: the frames from `frame` up to its root.
    fn chain(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        while let Some(e) = self.edges.get(out.last().unwrap()) {
            if out.contains(&e.parent) || out.len() > 64 {
                break; // a loop in the tree: stop rather than spin
            }
            out.push(e.parent.clone());
        }
        out
    }

    fn known(&self, f: &str) -> bool {
        self.edges.contains_key(f) || self.edges.values().any(|e| e.parent == f)
    }

    /// [`TfBuffer::lookup`], but only by interpolation: if a moving transform on the chain has
    /// no sample at or after `stamp` yet, [`TfError::NotYet`] — wait for it rather than reuse an
    /// older one (what tf2's message filter does), so results do not depend on arrival order.
    pub fn lookup_interpolated(&self, target: &str, source: &str, stamp: f64) -> Result<Isometry3<f64>, TfError> {
        let t = self.lookup(target, source, stamp)?;
        let (up_s, up_t) = (self.chain(source.trim_start_matches('/')), self.chain(target.trim_start_matches('/')));
        let root = up_s.iter().find(|f| up_t.contains(f)).expect("lookup found a chain");
        let used = up_s.iter().take_while(|f| *f != root).chain(up_t.iter().take_while(|f| *f != root));
        for f in used {
            let e = &self.edges[f.as_str()];
            let last = e.history[e.history.len() - 1].stamp;
            // An edge holding transforms that may be a jump back waits: its history may be of
            // another run of the bag (answering from it maps this run's frame into the last
            // run's map), until the jump is taken or the strays are let go.
            if !e.fixed && (last < stamp || !e.pending.is_empty()) {
                return Err(TfError::NotYet { parent: e.parent.clone(), child: f.clone(), stamp, last });
            }
        }
        Ok(t)
    }

    /// `target ← source` at `stamp` [s]: maps coordinates in `source` to `target`.
    pub fn lookup(&self, target: &str, source: &str, stamp: f64) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (target.trim_start_matches('/'), source.trim_start_matches('/'));
        for f in [target, source] {
            if !self.known(f) {
                return Err(TfError::UnknownFrame(f.into()));
            }
        }
        let (up_s, up_t) = (self.chain(source), self.chain(target));
        let common =
            up_s.iter().position(|f| up_t.contains(f)).ok_or_else(|| TfError::NoChain(target.into(), source.into()))?;
        let root = &up_s[common];
        // root ← frame, composed edge by edge.
        let to_root = |chain: &[String]| -> Result<Isometry3<f64>, TfError> {
            let mut acc = Isometry3::identity();
            for f in chain.iter().take_while(|f| *f != root) {
                acc = self.edge_at(f, stamp)? * acc;
            }
            Ok(acc)
        };
        let root_from_source = to_root(&up_s)?;
        let root_from_target = to_root(&up_t)?;
        Ok(root_from_target.inverse() * root_from_source)
    }
}

/// Yaw [rad] of a transform's x axis in its parent frame (a robot's heading, for drive commands).
pub fn heading(iso: &Isometry3<f64>) -> f64 {
    let x = iso.rotation * Vector3::x();
    x.y.atan2(x.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::geometry_msgs::{Quaternion as Q, Transform, Vector3 as V};
    use crate::msgs::std_msgs::Header;

    fn tf(parent: &str, child: &str, t: f64, xyz: [f64; 3], yaw: f64) -> TransformStamped {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        TransformStamped {
            header: Header {
                frame_id: parent.into(),
                stamp: rosrust::Time { sec: t.floor() as u32, nsec: ((t - t.floor()) * 1e9) as u32 },
                ..Default::default()
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: V { x: xyz[0], y: xyz[1], z: xyz[2] },
                rotation: Q { x: q.i, y: q.j, z: q.k, w: q.w },
            },
        }
    }

    #[test]
    fn chains_and_interpolates() {
        let mut b = TfBuffer::default();
        b.insert(&TFMessage {
            transforms: vec![
                tf("odom", "base_link", 10.0, [0.0, 0.0, 0.0], 0.0),
                tf("base_link", "camera", 10.0, [0.1, 0.0, 1.0], 0.0),
            ],
        });
        b.insert(&TFMessage {
            transforms: vec![
                tf("odom", "base_link", 11.0, [1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2),
                tf("base_link", "camera", 11.0, [0.1, 0.0, 1.0], 0.0),
            ],
        });
        let odom_from_cam = b.lookup("odom", "camera", 10.5).unwrap();
        let p = odom_from_cam * nalgebra::Point3::origin();
        // Base halfway (0.5, 0) and turned 45°: the camera 0.1 ahead of it.
        assert!((p.x - (0.5 + 0.1 * std::f64::consts::FRAC_1_SQRT_2)).abs() < 1e-9 && (p.z - 1.0).abs() < 1e-9, "{p}");
        assert!((heading(&odom_from_cam) - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        // And the inverse direction.
        let cam_from_odom = b.lookup("camera", "odom", 10.5).unwrap();
        assert!((cam_from_odom * odom_from_cam).translation.vector.norm() < 1e-9);
    }

    #[test]
    fn unknown_stale_and_invalid() {
        let mut b = TfBuffer::default();
        b.insert(&TFMessage { transforms: vec![tf("odom", "base_link", 10.0, [0.0; 3], 0.0)] });
        assert_eq!(b.lookup("odom", "camera", 10.0).unwrap_err(), TfError::UnknownFrame("camera".into()));
        assert!(matches!(b.lookup("odom", "base_link", 12.0).unwrap_err(), TfError::Stale { .. }));
        assert!(b.lookup("odom", "base_link", 10.1).is_ok(), "within tolerance");
        b.insert(&TFMessage { transforms: vec![tf("map", "other", 10.0, [0.0; 3], 0.0)] });
        assert_eq!(b.lookup("odom", "other", 10.0).unwrap_err(), TfError::NoChain("odom".into(), "other".into()));
        let mut bad = tf("odom", "base_link", 10.5, [f64::NAN, 0.0, 0.0], 0.0);
        bad.transform.rotation.w = 0.0;
        let errs = b.insert(&TFMessage { transforms: vec![bad] });
        assert_eq!(errs, vec![TfError::Invalid { parent: "odom".into(), child: "base_link".into() }]);
    }

    #[test]
    fn loops_and_unnamed_frames_are_refused() {
        let mut b = TfBuffer::default();
        assert!(b
            .insert(&TFMessage {
                transforms: vec![
                    tf("odom", "base_link", 1.0, [1.0, 0.0, 0.0], 0.0),
                    tf("base_link", "camera", 1.0, [0.0; 3], 0.0)
                ]
            })
            .is_empty());
        // odom as a child of base_link, or of camera: each would close a loop.
        let errs = b.insert_static(&TFMessage {
            transforms: vec![tf("base_link", "odom", 0.0, [0.0; 3], 0.0), tf("camera", "odom", 0.0, [0.0; 3], 0.0)],
        });
        assert_eq!(errs.len(), 2, "{errs:?}");
        assert_eq!(
            errs[0].to_string(),
            "tf \"base_link\" -> \"odom\" would close a loop (\"odom\" is already above \"base_link\")"
        );
        let errs = b
            .insert(&TFMessage { transforms: vec![tf("", "x", 1.0, [0.0; 3], 0.0), tf("a", "a", 1.0, [0.0; 3], 0.0)] });
        assert!(errs.iter().all(|e| matches!(e, TfError::BadFrames { .. })), "{errs:?}");
        // The tree is as it was.
        let t = b.lookup("odom", "camera", 1.0).unwrap();
        assert!((t.translation.vector.x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn one_stray_transform_far_in_the_past_or_future_is_no_jump() {
        let tf1 = |t: f64, x: f64| TFMessage { transforms: vec![tf("odom", "base_link", t, [x, 0.0, 0.0], 0.0)] };
        for clock in [0.0, 1000.0] {
            let mut b = TfBuffer::default();
            let at = |b: &mut TfBuffer, t: f64, x: f64| {
                let c = if clock > 0.0 { t.max(clock) } else { 0.0 };
                b.insert_at(&tf1(t, x), c)
            };
            for k in 0..20 {
                assert!(at(&mut b, 1000.0 + k as f64 * 0.05, 0.0).is_empty());
            }
            // One far in the past, one far in the future, between good ones.
            let past = b.insert_at(&tf1(3.0, 99.0), if clock > 0.0 { 1001.0 } else { 0.0 });
            let future = b.insert_at(&tf1(4294967295.0, 99.0), if clock > 0.0 { 1001.0 } else { 0.0 });
            let next = at(&mut b, 1001.0, 0.0);
            assert_eq!(b.jumps_back, 0, "clock {clock}: no jump");
            let said: Vec<String> = past.iter().chain(&future).chain(&next).map(|e| e.to_string()).collect();
            assert!(!said.is_empty() && said.iter().all(|e| e.contains("ignored")), "clock {clock}: {said:?}");
            let t = b.lookup("odom", "base_link", 1000.5).unwrap();
            assert_eq!(t.translation.x, 0.0, "clock {clock}: the history is whole");
        }
        // With a clock that went back too, one transform is enough: a bag played again.
        let mut b = TfBuffer::default();
        b.insert_at(&tf1(1000.0, 0.0), 1000.0);
        b.insert_at(&tf1(1000.1, 0.0), 1000.1);
        assert!(b.insert_at(&tf1(500.0, 5.0), 500.0).is_empty());
        assert_eq!(b.jumps_back, 1);
        assert_eq!(b.lookup("odom", "base_link", 500.0).unwrap().translation.x, 5.0);
        // A bag's first transform may come a moment before its /clock: held, then taken.
        let mut b = TfBuffer::default();
        b.insert_at(&tf1(1000.0, 0.0), 1000.0);
        b.insert_at(&tf1(1000.1, 0.0), 1000.1);
        assert!(b.insert_at(&tf1(500.0, 5.0), 1000.1).is_empty());
        assert_eq!(b.jumps_back, 0, "the clock has not gone back yet");
        assert!(
            matches!(b.lookup_interpolated("odom", "base_link", 1000.0), Err(TfError::NotYet { .. })),
            "while it may be a jump, the old run's history answers nothing"
        );
        assert!(b.insert_at(&tf1(500.05, 5.0), 500.05).is_empty());
        assert_eq!(b.jumps_back, 1);
        assert_eq!(b.lookup("odom", "base_link", 500.0).unwrap().translation.x, 5.0, "the held one kept");
    }

    #[test]
    fn a_stale_stray_edge_gives_way_to_the_odometry() {
        let mut b = TfBuffer::default();
        let odometry = |t: f64| TFMessage {
            transforms: vec![
                tf("odom", "base_link", t, [t - 1000.0, 0.0, 0.0], 0.0),
                tf("base_link", "camera", t, [0.1, 0.0, 1.0], 0.0),
            ],
        };
        assert!(b.insert(&odometry(1000.0)).is_empty());
        // Strays stamped long before (what the fuzzer sent): odom made a child of stray, stray of
        // base_link. The first is taken (nothing of a loop yet); the second closes one and the
        // odometry's edge, stale by its clock, gives way.
        let strays = TFMessage {
            transforms: vec![tf("base_link", "stray", 7.0, [0.0; 3], 0.0), tf("stray", "odom", 7.0, [0.0; 3], 0.0)],
        };
        assert!(b.insert(&strays).is_empty());
        // The odometry goes on: its next transform would close the loop the other way, and the
        // stray edge is the stale one now.
        assert!(b.insert(&odometry(1000.1)).is_empty());
        assert!(b.insert(&odometry(1000.2)).is_empty());
        let t = b.lookup("odom", "camera", 1000.2).unwrap();
        assert!((t.translation.vector.x - 0.3).abs() < 1e-9, "{t}");
        // A loop of fresh edges is still refused.
        let errs = b.insert(&TFMessage { transforms: vec![tf("camera", "odom", 1000.2, [0.0; 3], 0.0)] });
        assert!(matches!(errs[..], [TfError::Loop { .. }]), "{errs:?}");
    }

    #[test]
    fn static_and_not_yet() {
        let mut b = TfBuffer::default();
        b.insert_static(&TFMessage { transforms: vec![tf("base_link", "camera", 0.0, [0.1, 0.0, 1.0], 0.0)] });
        b.insert(&TFMessage { transforms: vec![tf("odom", "base_link", 10.0, [0.0; 3], 0.0)] });
        b.insert(&TFMessage { transforms: vec![tf("odom", "base_link", 10.1, [0.1, 0.0, 0.0], 0.0)] });
        // Static: valid long after its stamp.
        let p = b.lookup_interpolated("odom", "camera", 10.05).unwrap() * nalgebra::Point3::origin();
        assert!((p.x - 0.15).abs() < 1e-9, "{p}");
        // The odom edge has not reached 10.15: lookup reuses 10.1, lookup_interpolated waits.
        assert!(b.lookup("odom", "camera", 10.15).is_ok());
        assert!(matches!(b.lookup_interpolated("odom", "camera", 10.15), Err(TfError::NotYet { .. })));
        b.insert(&TFMessage { transforms: vec![tf("odom", "base_link", 10.2, [0.2, 0.0, 0.0], 0.0)] });
        assert!(b.lookup_interpolated("odom", "camera", 10.15).is_ok());
        // At a sample's own stamp the answer does not depend on whether a later one came.
        let mut c = TfBuffer::default();
        let turn = |t| tf("odom", "base_link", t, [0.3, 0.1, 0.0], 0.7);
        c.insert(&TFMessage { transforms: vec![turn(10.0)] });
        let alone = c.lookup("odom", "base_link", 10.0).unwrap();
        c.insert(&TFMessage { transforms: vec![tf("odom", "base_link", 10.1, [0.5, 0.2, 0.0], 0.9)] });
        assert_eq!(c.lookup("odom", "base_link", 10.0).unwrap(), alone, "bit for bit");
    }

    #[test]
    fn time_jumping_back_clears_the_dynamic_history() {
        let mut b = TfBuffer::default();
        let tf = |parent: &str, child: &str, t: f64, x: f64| TFMessage {
            transforms: vec![tf(parent, child, t, [x, 0.0, 0.0], 0.0)],
        };
        b.insert_static(&tf("base_link", "camera", 0.0, 0.5));
        for k in 0..50 {
            b.insert(&tf("odom", "base_link", 100.0 + k as f64 * 0.1, k as f64));
        }
        assert_eq!(b.jumps_back, 0);
        // The bag starts again at 100 s: without the reset, 10 s of newer history would make
        // these samples too old to keep. With no clock, three in a row make the jump.
        assert!(b.insert(&tf("odom", "base_link", 100.0, -7.0)).is_empty());
        assert!(b.insert(&tf("odom", "base_link", 100.05, -7.0)).is_empty());
        assert_eq!(b.jumps_back, 0, "two transforms back are not yet a jump");
        b.insert(&tf("odom", "base_link", 100.1, -7.0));
        assert_eq!(b.jumps_back, 1);
        let t = b.lookup("odom", "camera", 100.0).unwrap();
        assert!((t.translation.x - -6.5).abs() < 1e-9, "the new sample and the static camera: {}", t.translation.x);
        b.insert(&tf("odom", "base_link", 100.5, -6.0));
        assert_eq!(b.jumps_back, 1, "forward again");
        // Another publisher whose stamps lag 3 s behind is no jump.
        b.insert(&tf("map", "odom", 97.5, 0.0));
        b.insert(&tf("map", "odom", 97.6, 0.0));
        assert_eq!(b.jumps_back, 1, "a lagging edge is not time going back");
    }
}

//! `terrain_costmap`'s unit tests: the node on the in-memory bus, no master.

use super::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use terrain_core::cost::{FREE, INSCRIBED};
use terrain_core::{PinholeCamera, Point3f, PointCloud};
use terrain_ros::msg_convert::{image_msg, labelled_cloud_msg};
use terrain_ros::msgs::geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3 as V3};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::Params;
use terrain_ros::MemoryBus;

const CAM: PinholeCamera = PinholeCamera { width: 320, height: 240, fx: 200.0, fy: 200.0, cx: 160.0, cy: 120.0 };

fn header(frame: &str, t: f64) -> Header {
    Header { frame_id: frame.into(), stamp: rosrust::Time::from_nanos((t * 1e9) as i64), ..Default::default() }
}

fn tf(parent: &str, child: &str, t: f64, iso: Isometry3<f64>) -> TransformStamped {
    let (v, q) = (iso.translation.vector, iso.rotation);
    TransformStamped {
        header: header(parent, t),
        child_frame_id: child.into(),
        transform: Transform {
            translation: V3 { x: v.x, y: v.y, z: v.z },
            rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
        },
    }
}

/// odom → base_link (robot at x = `x`) → optical frame 1 m up, looking along base x.
fn tfs(t: f64, x: f64) -> TFMessage {
    let base = Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity());
    // Optical z forward = base x, optical x right = base −y, optical y down = base −z.
    let rot = nalgebra::Rotation3::from_basis_unchecked(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let cam = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), UnitQuaternion::from_rotation_matrix(&rot));
    TFMessage { transforms: vec![tf("odom", "base_link", t, base), tf("base_link", "cam", t, cam)] }
}

/// Flat ground 1 m below the camera from 1 to 6 m ahead, and a 30 cm box 3 m ahead.
fn cloud(t: f64) -> PointCloud2 {
    let mut pts = Vec::new();
    // 2.5 cm apart: every 5 cm cell gets points.
    for i in 0..80 {
        for j in 0..200 {
            pts.push(Point3f::new(-1.0 + i as f32 * 0.025, 1.0, 1.0 + j as f32 * 0.025));
        }
    }
    for i in 0..8 {
        for j in 0..6 {
            pts.push(Point3f::new(-0.2 + i as f32 * 0.05, 0.7 + j as f32 * 0.05, 3.0));
        }
    }
    let h: Vec<f32> = pts.iter().map(|p| 1.0 - p.y).collect();
    let labels = vec![0; pts.len()];
    labelled_cloud_msg(&PointCloud { points: pts, ..Default::default() }, &h, &labels, header("cam", t))
}

/// The left camera's model, stamped as the frame of `t` (a camera sends one with every image).
fn info(t: f64) -> CameraInfo {
    let mut i = CameraInfo { header: header("cam", t), width: CAM.width, height: CAM.height, ..Default::default() };
    i.P = [CAM.fx, 0.0, CAM.cx, 0.0, 0.0, CAM.fy, CAM.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    i
}

fn plane(t: f64) -> ModelCoefficients {
    ModelCoefficients { header: header("cam", t), values: vec![0.0, -1.0, 0.0, 1.0] }
}

/// The classifier's two images for one frame: every pixel `cost` (or untaught's 254), confident.
fn classifier(bus: &MemoryBus, t: f64, cost: u8) {
    classifier_with(bus, t, cost, 0.95)
}

fn classifier_with(bus: &MemoryBus, t: f64, cost: u8, confidence: f32) {
    let n = (CAM.width * CAM.height) as usize;
    let f = |v: f32| (0..n).flat_map(|_| v.to_le_bytes()).collect::<Vec<u8>>();
    let (w, h) = (CAM.width as usize, CAM.height as usize);
    bus.inject(TOPIC_COST, image_msg(header("cam", t), w, h, "mono8", vec![cost; n]));
    bus.inject(TOPIC_CONFIDENCE, image_msg(header("cam", t), w, h, "32FC1", f(confidence)));
}

/// The node with its default parameters: maps wait for the classifier's frame.
fn node(bus: &MemoryBus) -> Vec<Subscription> {
    node_waiting(bus, None)
}

fn node_waiting(bus: &MemoryBus, classifier_wait_frames: Option<usize>) -> Vec<Subscription> {
    let unset = std::collections::HashMap::new();
    let mut p = Params::new(&unset);
    let mut params = CostmapParams::read(&mut p);
    p.finish().unwrap();
    if let Some(w) = classifier_wait_frames {
        params.classifier_wait_frames = w;
    }
    start(bus, params).unwrap()
}

/// A stereo-only node: maps published at once.
fn stereo_node(bus: &MemoryBus) -> Vec<Subscription> {
    node_waiting(bus, Some(0))
}

fn cost_at(m: &OccupancyGrid, x: f64, y: f64) -> i8 {
    let (col, row) = (
        ((x - m.info.origin.position.x) / m.info.resolution as f64) as usize,
        ((y - m.info.origin.position.y) / m.info.resolution as f64) as usize,
    );
    m.data[row * m.info.width as usize + col]
}

fn status(bus: &MemoryBus) -> Vec<String> {
    bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect()
}

#[test]
fn stereo_obstacles_are_lethal_and_inflated() {
    let bus = MemoryBus::new();
    let _s = stereo_node(&bus);
    bus.inject(TOPIC_TF, tfs(10.0, 2.0));
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    bus.spin();
    assert!(bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(), "the cloud waits for its ground plane");
    bus.inject(TOPIC_PLANE, plane(10.0));
    bus.spin();
    let maps = bus.published::<OccupancyGrid>(TOPIC_COSTMAP);
    let m = &maps[0];
    assert_eq!((m.info.width, m.info.height, m.info.resolution, m.header.frame_id.as_str()), (300, 300, 0.05, "odom"));
    // Centred on the robot at x = 2; the box 3 m ahead of it.
    assert!((m.info.origin.position.x - (2.0 - 7.5)).abs() < 1e-9);
    assert_eq!(cost_at(m, 5.02, 0.0), LETHAL);
    assert_eq!(cost_at(m, 5.02, 0.27), INSCRIBED, "within the robot's half-width of the box");
    assert_eq!(cost_at(m, 4.0, 0.0), FREE, "flat ground");
    assert_eq!(cost_at(m, 2.0, 5.0), UNKNOWN, "never seen");
    assert_eq!(cost_at(&bus.published::<OccupancyGrid>(TOPIC_STEREO_ONLY)[0], 5.02, 0.0), LETHAL);
    assert!(status(&bus)[0].starts_with("OK: 300x300 map at 0.05 m/cell"), "{:?}", status(&bus));
}

#[test]
fn the_layers_param_picks_the_map() {
    use terrain_ros::params::ParamValue;
    let read = |layers: &str| {
        let set = std::collections::HashMap::from([("layers".to_string(), ParamValue::Str(layers.into()))]);
        let mut p = Params::new(&set);
        let params = CostmapParams::read(&mut p);
        p.finish().map(|_| params)
    };
    // Without inflation the box is lethal and its neighbour, inside the robot's half-width, free.
    let bus = MemoryBus::new();
    let params = read("fusion").unwrap();
    let _s = start(&bus, CostmapParams { classifier_wait_frames: 0, ..params }).unwrap();
    bus.inject(TOPIC_TF, tfs(10.0, 2.0));
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    bus.inject(TOPIC_PLANE, plane(10.0));
    bus.spin();
    let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!((cost_at(&m, 5.02, 0.0), cost_at(&m, 5.02, 0.27)), (LETHAL, FREE));
    // An unknown layer is a parameter error naming the known ones.
    let e = read("fusion,lidar").unwrap_err().0.join("\n");
    assert!(e.contains("~layers") && e.contains("\"lidar\"") && e.contains("stereo_only"), "{e}");
}

#[test]
fn live_tuning_shows_in_the_next_map() {
    use terrain_ros::params::ParamValue;
    use terrain_ros::reconfigure::Tuning;
    let bus = MemoryBus::new();
    let unset = std::collections::HashMap::new();
    let mut p = Params::new(&unset);
    let params = CostmapParams { classifier_wait_frames: 0, ..CostmapParams::read(&mut p) };
    let mut tuning = Tuning::new(Box::new(CostmapParams::read), p.specs(), &tunable()).unwrap();
    let started = start_tunable(&bus, params).unwrap();
    let frame = |t: f64| {
        bus.inject(TOPIC_TF, tfs(t, 2.0));
        bus.inject(TOPIC_LABELLED, cloud(t));
        bus.inject(TOPIC_PLANE, plane(t));
        bus.spin();
        bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap()
    };
    let m = frame(10.0);
    // The box's side is at y = 0.25; 0.35 m beyond it, inflated but not inscribed.
    let beside = cost_at(&m, 5.02, 0.6);
    assert!(beside > FREE && beside < INSCRIBED, "0.35 m from the box with a 0.15 m half-width: {beside}");
    // As the dynamic_reconfigure server does it: validated by the node's own read, then handed over.
    let (p, changed) = tuning.set(&[("robot_half_width_m".into(), ParamValue::Float(0.5))]).unwrap();
    assert_eq!(changed.len(), 1);
    (started.retune.as_ref().expect("the cost map is tunable"))(CostmapParams { classifier_wait_frames: 0, ..p });
    let m = frame(10.1);
    assert_eq!(cost_at(&m, 5.02, 0.6), INSCRIBED, "within the new 0.5 m half-width");
    // A frame-level setting is not tunable; a height out of range is refused.
    assert!(tuning.set(&[("size_m".into(), ParamValue::Float(30.0))]).is_err());
    assert!(tuning.set(&[("override_height_m".into(), ParamValue::Float(-1.0))]).unwrap_err()[0]
        .contains("outside [0.01, 5]"));
}

#[test]
fn a_cloud_ahead_of_tf_waits_for_it() {
    let bus = MemoryBus::new();
    let _s = stereo_node(&bus);
    bus.inject(TOPIC_TF, tfs(9.9, 1.0));
    bus.inject(TOPIC_PLANE, plane(10.0));
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    bus.spin();
    assert!(bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(), "tf has not reached 10.0 s yet");
    bus.inject(TOPIC_TF, tfs(10.1, 3.0));
    bus.spin();
    let m = &bus.published::<OccupancyGrid>(TOPIC_COSTMAP)[0];
    // Robot at x = 2 at 10.0 s (halfway): the box 3 m ahead of it.
    assert_eq!(cost_at(m, 5.02, 0.0), LETHAL);
    assert_eq!(cost_at(m, 4.0, 0.0), FREE);
}

/// One stereo frame at `t` (tf, camera_info, cloud, plane) with the robot at x = 0.
fn stereo(bus: &MemoryBus, t: f64) {
    bus.inject(TOPIC_TF, tfs(t, 0.0));
    bus.inject(TOPIC_CAMERA_INFO, info(t));
    bus.inject(TOPIC_LABELLED, cloud(t));
    bus.inject(TOPIC_PLANE, plane(t));
}

#[test]
fn the_classifier_decides_flat_ground_and_textureless_ground() {
    let bus = MemoryBus::new();
    let _s = node(&bus);
    stereo(&bus, 10.0);
    bus.spin();
    assert!(
        bus.published::<OccupancyGrid>(TOPIC_COSTMAP).is_empty(),
        "the map waits for the classifier's frame of its stamp"
    );
    classifier(&bus, 10.0, 100); // "mud" everywhere
    bus.spin();
    let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    let stereo_only = bus.published::<OccupancyGrid>(TOPIC_STEREO_ONLY).pop().unwrap();
    assert_eq!(cost_at(&stereo_only, 2.0, 0.0), FREE, "stereo alone: flat is drivable");
    assert_eq!(cost_at(&m, 2.0, 0.0), LETHAL, "taught: this flat ground is an obstacle");
    // 7 m ahead: beyond the stereo cloud, only the classifier, on the ground plane.
    assert_eq!(cost_at(&stereo_only, 7.0, 0.0), UNKNOWN);
    assert_eq!(cost_at(&m, 7.0, 0.0), LETHAL);

    // Drivable votes cannot clear the box: it stands above the override height.
    stereo(&bus, 10.1);
    classifier(&bus, 10.1, 0);
    bus.spin();
    let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!(cost_at(&last, 3.02, 0.0), LETHAL);
    assert_eq!(cost_at(&last, 2.0, 0.0), LETHAL, "of equally sure votes from as near, the costlier stays");
    stereo(&bus, 10.2);
    classifier_with(&bus, 10.2, 0, 0.99);
    bus.spin();
    let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!(cost_at(&last, 2.0, 0.0), FREE, "a surer vote from as near repaints the ground");
}

#[test]
fn untaught_ground_is_never_free_and_its_cost_tunes_live() {
    use terrain_core::cost::UNTAUGHT_COST_PIXEL;
    use terrain_ros::params::ParamValue;
    use terrain_ros::reconfigure::Tuning;
    let bus = MemoryBus::new();
    let unset = std::collections::HashMap::new();
    let mut p = Params::new(&unset);
    let params = CostmapParams::read(&mut p);
    let mut tuning = Tuning::new(Box::new(CostmapParams::read), p.specs(), &tunable()).unwrap();
    let started = start_tunable(&bus, params).unwrap();
    stereo(&bus, 10.0);
    classifier(&bus, 10.0, UNTAUGHT_COST_PIXEL);
    bus.spin();
    let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    let stereo_only = bus.published::<OccupancyGrid>(TOPIC_STEREO_ONLY).pop().unwrap();
    assert_eq!(cost_at(&stereo_only, 2.0, 0.0), FREE, "stereo alone: flat is drivable");
    assert_eq!(cost_at(&m, 2.0, 0.0), LETHAL, "untaught flat ground: lethal by default");
    assert_eq!(cost_at(&m, 7.0, 0.0), LETHAL, "untaught beyond stereo's reach too");
    let (p, _) = tuning.set(&[("untaught_cost".into(), ParamValue::Float(60.0))]).unwrap();
    (started.retune.as_ref().expect("the cost map is tunable"))(p);
    stereo(&bus, 10.1);
    classifier(&bus, 10.1, UNTAUGHT_COST_PIXEL);
    bus.spin();
    let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!(cost_at(&m, 7.0, 0.0), 60, "the retuned untaught cost");
    assert_eq!(cost_at(&m, 3.02, 0.0), LETHAL, "the box stands above the override height: still lethal");
    // Taught votes, surer than the untaught ones, repaint the ground.
    stereo(&bus, 10.2);
    classifier_with(&bus, 10.2, 0, 0.99);
    bus.spin();
    let m = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!(cost_at(&m, 7.0, 0.0), FREE);
}

/// Published maps: (stamp [ns], cells).
fn maps(bus: &MemoryBus) -> Vec<(i64, Vec<i8>)> {
    bus.published::<OccupancyGrid>(TOPIC_COSTMAP).into_iter().map(|m| (m.header.stamp.nanos(), m.data)).collect()
}

#[test]
fn maps_wait_for_the_classifier_frame_of_their_stamp_whatever_the_arrival_order() {
    // Stereo frames at 10.0 … 10.4; the classifier labels 10.0 to 10.2 as mud everywhere,
    // then 10.3 and 10.4 as drivable, surer.
    let costs = [(10.0, 100), (10.1, 100), (10.2, 100), (10.3, 0), (10.4, 0)];
    let classifier =
        |bus: &MemoryBus, t: f64, cost: u8| classifier_with(bus, t, cost, if cost == 0 { 0.99 } else { 0.95 });
    let in_order = MemoryBus::new();
    let _a = node(&in_order);
    for k in 0..5 {
        let t = 10.0 + k as f64 * 0.1;
        stereo(&in_order, t);
        if let Some(&(t, c)) = costs.iter().find(|(s, _)| (s - t).abs() < 1e-9) {
            classifier(&in_order, t, c);
        }
        in_order.spin();
    }
    // The classifier two frames behind stereo, then 10.3's images before its cloud.
    let late = MemoryBus::new();
    let _b = node(&late);
    stereo(&late, 10.0);
    stereo(&late, 10.1);
    late.spin();
    assert!(maps(&late).is_empty(), "map 10.0 waits for the classifier");
    classifier(&late, 10.0, 100);
    late.spin();
    assert_eq!(maps(&late).len(), 1, "10.1 waits: the classifier may still label it");
    stereo(&late, 10.2);
    classifier(&late, 10.1, 100);
    classifier(&late, 10.2, 100);
    classifier(&late, 10.3, 0);
    late.spin();
    stereo(&late, 10.3);
    stereo(&late, 10.4);
    classifier(&late, 10.4, 0);
    late.spin();
    let (a, b) = (maps(&in_order), maps(&late));
    assert_eq!(
        a.iter().map(|m| m.0).collect::<Vec<_>>(),
        (0..5).map(|k| 10_000_000_000 + k * 100_000_000).collect::<Vec<_>>()
    );
    assert!(a == b, "the same frames give the same maps, bit for bit, whatever order they arrive in");
    assert_eq!(
        cost_at(&in_order.published::<OccupancyGrid>(TOPIC_COSTMAP)[2], 2.0, 0.0),
        LETHAL,
        "map 10.2 has its classifier frame"
    );
    assert_eq!(cost_at(&in_order.published::<OccupancyGrid>(TOPIC_COSTMAP)[3], 2.0, 0.0), FREE, "and 10.3 its own");
    // Each map fused exactly its own classifier frame.
    let fused: Vec<String> = in_order
        .published::<terrain_ros::msgs::diagnostic_msgs::DiagnosticArray>(TOPIC_DIAGNOSTICS)
        .iter()
        .flat_map(|d| {
            d.status
                .iter()
                .flat_map(|s| s.values.iter().filter(|v| v.key == "classifier_frames").map(|v| v.value.clone()))
        })
        .collect();
    assert_eq!(fused, ["1"; 5]);
}

#[test]
fn once_the_classifier_drops_frames_maps_stop_waiting_until_it_keeps_up_again() {
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let t = |k: usize| 10.0 + k as f64 * 0.1;
    let step = |k: usize, label: bool| {
        stereo(&bus, t(k));
        bus.spin();
        let at_once = maps(&bus).len();
        if label {
            classifier(&bus, t(k), 100);
            bus.spin();
        }
        at_once
    };
    assert_eq!(step(0, true), 0, "map 0 waits for its classifier frame");
    assert_eq!(maps(&bus).len(), 1);
    assert_eq!(step(1, false), 1, "map 1 waits: the classifier may still send it");
    assert_eq!(step(2, true), 1);
    assert_eq!(maps(&bus).len(), 3, "frame 2 came: 1 was dropped, so map 1 goes without it, map 2 with");
    // The classifier dropped a frame: maps no longer wait, while that drop is among the last
    // KEEP_UP_WINDOW maps, even though it labels each frame (just after its cloud).
    for k in 3..3 + KEEP_UP_WINDOW - 1 {
        assert_eq!(step(k, true), k + 1, "map {k} at once");
    }
    // Frame 1 has left the window: every recent frame was labelled, so maps wait again.
    let k = 2 + KEEP_UP_WINDOW;
    assert_eq!(step(k, true), k, "map {k} waits for its classifier frame again");
    assert_eq!(maps(&bus).len(), k + 1);
}

#[test]
fn without_a_classifier_maps_stop_waiting_for_it() {
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let wait = CostmapParams::read(&mut Params::new(&std::collections::HashMap::new())).classifier_wait_frames;
    // Each map waits until `wait` newer clouds are ready; after twice that many maps without
    // a classifier frame, they are published at once.
    let mut published = Vec::new();
    for k in 0..12 {
        stereo(&bus, 10.0 + k as f64 * 0.1);
        bus.spin();
        published.push(maps(&bus).len());
    }
    let expect: Vec<usize> = (0..12)
        .map(|k| {
            if k < wait {
                0
            } else if k < 3 * wait {
                k + 1 - wait
            } else {
                k + 1
            }
        })
        .collect();
    assert_eq!(published, expect);
    // A classifier frame brings the wait back.
    classifier(&bus, 11.2, 100);
    stereo(&bus, 11.2);
    stereo(&bus, 11.3);
    bus.spin();
    assert_eq!(
        maps(&bus).len(),
        14,
        "11.2 with its frame, and 11.3 at once: the classifier has yet to show that it keeps up"
    );
}

#[test]
fn a_bag_played_again_starts_a_fresh_map() {
    let bus = MemoryBus::new();
    let _s = stereo_node(&bus);
    for t in [10.0, 10.1, 10.2] {
        stereo(&bus, t);
    }
    bus.spin();
    assert_eq!(cost_at(&maps_full(&bus).pop().unwrap(), 3.02, 0.0), LETHAL, "the box 3 m ahead");
    // The clock goes back to 5 s (a bag played again with --clock) and the robot is 3 m further
    // back: the box is now at 0.02, and 3.02 lies beyond what this cloud sees.
    bus.set_now(5.0);
    bus.inject(TOPIC_TF, tfs(5.0, -3.0));
    bus.inject(TOPIC_LABELLED, cloud(5.0));
    bus.inject(TOPIC_PLANE, plane(5.0));
    bus.spin();
    let m = maps_full(&bus).pop().unwrap();
    assert_eq!(m.header.stamp.seconds(), 5.0);
    assert_eq!(cost_at(&m, 0.02, 0.0), LETHAL);
    assert_eq!(cost_at(&m, 3.02, 0.0), UNKNOWN, "the first pass's evidence is gone");
    assert!(status(&bus).iter().any(|s| s.starts_with("WARN: time jumped back")), "{:?}", status(&bus));
}

#[test]
fn one_stray_tf_far_in_the_past_or_future_clears_nothing() {
    for clock in [false, true] {
        let bus = MemoryBus::new();
        let _s = stereo_node(&bus);
        let frame = |t: f64| {
            if clock {
                bus.set_now(t);
            }
            stereo(&bus, t);
            bus.spin();
        };
        for k in 0..3 {
            frame(10.0 + k as f64 * 0.1);
        }
        for stray in [0.5, 4294967295.0] {
            let mut m = tfs(stray, 50.0);
            m.transforms.truncate(1);
            bus.inject(TOPIC_TF, m);
        }
        frame(10.3);
        let m = maps_full(&bus).pop().unwrap();
        assert_eq!(m.header.stamp.seconds(), 10.3, "clock {clock}: the frame after the strays is mapped");
        assert_eq!(cost_at(&m, 3.02, 0.0), LETHAL, "clock {clock}: the map is whole");
        let s = status(&bus);
        assert!(!s.iter().any(|s| s.contains("time jumped back")), "clock {clock}: {s:#?}");
        assert!(s.last().unwrap().contains("tf_refused 2"), "clock {clock}: counted: {s:#?}");
        let logged: Vec<String> = bus.logs().into_iter().map(|(_, l)| l).collect();
        assert!(logged.iter().any(|l| l.starts_with("ignoring tf odom -> base_link")), "{logged:?}");
    }
}

fn maps_full(bus: &MemoryBus) -> Vec<OccupancyGrid> {
    bus.published::<OccupancyGrid>(TOPIC_COSTMAP)
}

#[test]
fn bad_inputs_are_reported_and_the_node_goes_on() {
    let bus = MemoryBus::new();
    // Maps at once: each bad input's report comes in the order it was sent.
    let _s = stereo_node(&bus);
    bus.inject(TOPIC_PLANE, plane(10.0));
    // A cloud with no tf yet: unknown frame.
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    // NaN odometry in tf: refused.
    let mut nan = tfs(10.0, 0.0);
    nan.transforms[0].transform.translation.x = f64::NAN;
    bus.inject(TOPIC_TF, nan);
    bus.inject(TOPIC_TF, tfs(10.0, 0.0));
    // A plain stereo cloud (no heights), a truncated one, and a stale one.
    let mut plain = cloud(10.0);
    plain.fields.truncate(3);
    bus.inject(TOPIC_LABELLED, plain);
    let mut truncated = cloud(10.0);
    truncated.data.truncate(100);
    bus.inject(TOPIC_LABELLED, truncated);
    bus.inject(TOPIC_PLANE, plane(30.0));
    bus.inject(TOPIC_LABELLED, cloud(30.0));
    // Classifier images: wrong encoding, then a frame whose camera_info has another size.
    bus.inject(TOPIC_COST, image_msg(header("cam", 10.0), 320, 240, "rgb8", vec![0; 320 * 240 * 3]));
    bus.inject(TOPIC_COST, image_msg(header("cam", 10.0), 320, 240, "mono8", vec![150; 320 * 240]));
    // A camera_info whose principal point is outside its image: refused.
    bus.inject(TOPIC_CAMERA_INFO, CameraInfo { width: 32, ..info(10.0) });
    bus.inject(TOPIC_PLANE, ModelCoefficients { header: header("cam", 10.0), values: vec![f32::NAN; 4] });
    // A good camera_info of another size: the classifier's images do not fit it.
    let mut small = info(10.0);
    (small.width, small.height, small.P[2], small.P[6]) = (32, 24, 16.0, 12.0);
    bus.inject(TOPIC_CAMERA_INFO, small);
    classifier(&bus, 10.0, 100);
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    // And a good frame after all of it.
    bus.inject(TOPIC_CAMERA_INFO, info(10.0));
    classifier(&bus, 10.0, 100);
    bus.inject(TOPIC_LABELLED, cloud(10.0));
    bus.spin();
    let s = status(&bus);
    let expect = [
        "WARN: stale or missing tf, cloud not mapped: frame \"odom\" is unknown to tf",
        "ERROR: dropping labelled cloud: PointCloud2 has no \"height\" field",
        "ERROR: dropping labelled cloud: PointCloud2 data is 100 bytes",
        "WARN: stale or missing tf, cloud not mapped: tf base_link -> cam has nothing within 0.2 s of t = 30.000",
        "ERROR: dropping classifier image: image encoding \"rgb8\"",
        "ERROR: dropping classifier image: cost image holds 150",
        "ERROR: camera_info refused: camera_info makes no sense: P's principal point (160, 120) is outside the 32x240 image",
        "ERROR: bad ground plane [NaN, NaN, NaN, NaN]",
        "WARN: classifier frame not mapped: camera_info is 32x24 but the classifier's images are 320x240",
        "WARN: 300x300 map",
        "OK: 300x300 map",
    ];
    assert_eq!(s.len(), expect.len(), "{s:#?}");
    for (got, want) in s.iter().zip(expect) {
        assert!(got.starts_with(want), "{got:?} should start with {want:?}\nall: {s:#?}");
    }
    // Each kind refused is counted, on the status and on /diagnostics.
    assert!(
        s.last().unwrap().ends_with("[since start: camera_infos_refused 1, classifier_frames_unmapped 1, classifier_images_refused 2, clouds_refused 2, clouds_unmapped 2, planes_refused 1, tf_refused 1]"),
        "{s:#?}"
    );
    assert!(
        bus.logs().iter().any(|(l, t)| *l == Level::Error && t.contains("is not a valid transform")),
        "NaN tf logged"
    );
    let last = bus.published::<OccupancyGrid>(TOPIC_COSTMAP).pop().unwrap();
    assert_eq!(cost_at(&last, 2.0, 0.0), LETHAL, "the good classifier frame was fused");
}

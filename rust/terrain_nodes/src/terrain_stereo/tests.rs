//! `terrain_stereo`'s unit tests: a simulated stereo pair through the node on the in-memory bus.

use super::*;
use terrain_ros::msg_convert::{cloud_from_msg, decode, image_msg};
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::MemoryBus;
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::{frames, ground_from_base, rosmsg, SimConfig};

/// The simulator's left and right images and camera_infos at `t` [s], and the left depth [m].
fn pair(t: f64) -> (Image, Image, CameraInfo, CameraInfo, Vec<f32>) {
    let cfg = SimConfig { width: 320, height: 240, ..SimConfig::default() };
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let stereo = cfg.stereo();
    let g = ground_from_base(&scene, &cfg, t) * cfg.base_from_camera();
    let (l, r) = (
        render(&scene, &stereo.left, &(g * cfg.camera_from_optical(false)), cfg.seed),
        render(&scene, &stereo.left, &(g * cfg.camera_from_optical(true)), cfg.seed),
    );
    let stamp = rosrust::Time::from_nanos((t * 1e9) as i64);
    let header = terrain_ros::msgs::std_msgs::Header { stamp, frame_id: frames::LEFT_OPTICAL.into(), seq: 1 };
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let time = terrain_bag::Time::from_secs_f64(t);
    let info =
        |right| decode::<CameraInfo>(&rosmsg::camera_info(1, time, frames::LEFT_OPTICAL, &stereo, right)).unwrap();
    (
        image_msg(header.clone(), w, h, "rgb8", l.rgb),
        image_msg(header, w, h, "rgb8", r.rgb),
        info(false),
        info(true),
        l.depth_m,
    )
}

fn node(bus: &MemoryBus) -> Vec<Subscription> {
    let unset = std::collections::HashMap::new();
    let mut p = Params::new(&unset);
    let params = StereoParams::read(&mut p);
    p.finish().unwrap();
    start(bus, params).unwrap()
}

#[test]
fn a_simulated_pair_gives_the_depth_the_simulator_rendered() {
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let (l, r, li, ri, depth) = pair(5.0);
    let raw = l.data.clone();
    // Parts in any order; nothing until all four of the stamp are in.
    bus.inject(TOPIC_RIGHT_INFO, ri);
    bus.inject(TOPIC_LEFT_IMAGE, l);
    bus.inject(TOPIC_LEFT_INFO, li);
    bus.spin();
    assert!(bus.published::<PointCloud2>(TOPIC_POINTS).is_empty());
    bus.inject(TOPIC_RIGHT_IMAGE, r);
    bus.spin();
    let msg = bus.published::<PointCloud2>(TOPIC_POINTS).pop().expect("a cloud");
    // The default matches the half-size pair: the cloud is organized at that size.
    assert_eq!((msg.width, msg.height, msg.header.frame_id.as_str()), (160, 120, frames::LEFT_OPTICAL));
    let cloud = cloud_from_msg(&msg).unwrap();
    let px = cloud.pixel.as_ref().unwrap();
    assert!(cloud.len() > 160 * 120 / 2, "only {} points", cloud.len());
    // Depth within 3 % of the rendered depth for nine in ten points nearer than 8 m.
    let near: Vec<f32> = cloud
        .points
        .iter()
        .zip(px)
        .filter_map(|(p, &(u, v))| {
            // Shrunk pixel (u, v) covers full-size pixels 2u..2u+1, 2v..2v+1.
            let truth = depth[(2 * v * 320 + 2 * u) as usize];
            (truth < 8.0).then(|| (p.z - truth).abs() / truth)
        })
        .collect();
    let good = near.iter().filter(|&&e| e < 0.03).count();
    assert!(good as f64 > 0.9 * near.len() as f64, "{good} of {} within 3 %", near.len());
    // The rectified left image for the classifier: the ideal camera's raw pixels themselves.
    let rect = bus.published::<Image>(TOPIC_LEFT_RECT).pop().expect("a rectified image");
    assert_eq!((rect.encoding.as_str(), rect.header.stamp, rect.data.len()), ("rgb8", msg.header.stamp, 320 * 240 * 3));
    assert!(rect.data == raw);
    let status = bus.published::<RosString>(TOPIC_STATUS);
    assert!(status[0].data.starts_with("OK: ") && status[0].data.contains("% of pixels with depth"), "{status:?}");
}

/// One stamp's four parts onto the bus, then every callback run.
fn feed(bus: &MemoryBus, l: Image, r: Image, li: CameraInfo, ri: CameraInfo) {
    bus.inject(TOPIC_LEFT_IMAGE, l);
    bus.inject(TOPIC_RIGHT_IMAGE, r);
    bus.inject(TOPIC_LEFT_INFO, li);
    bus.inject(TOPIC_RIGHT_INFO, ri);
    bus.spin();
}

#[test]
fn bad_pairs_are_reported_and_the_node_goes_on() {
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let (l, r, li, mut ri, _) = pair(5.0);
    ri.P[3] = 0.0; // no baseline
    let frame = |l, r, li, ri| feed(&bus, l, r, li, ri);
    frame(l, r, li, ri);
    assert!(bus.published::<PointCloud2>(TOPIC_POINTS).is_empty());
    assert!(bus.logs().iter().any(|(_, m)| m.contains("no plausible baseline")), "{:?}", bus.logs());
    // A wrong encoding at the next stamp, then a good frame.
    let (mut l2, r2, li2, ri2, _) = pair(5.1);
    l2.encoding = "16UC1".into();
    frame(l2, r2, li2, ri2);
    assert!(bus.logs().iter().any(|(_, m)| m.contains("left image")), "{:?}", bus.logs());
    let (l3, r3, li3, ri3, _) = pair(5.2);
    frame(l3, r3, li3, ri3);
    assert_eq!(bus.published::<PointCloud2>(TOPIC_POINTS).len(), 1, "the good frame after the bad ones");
}

#[test]
fn a_well_formed_pair_that_is_no_pair_is_refused_with_its_reason() {
    // #39's rows: a right image of the same bytes but 480x640 (its camera_info to match); NaN in
    // K; a right P[5] of inf; baselines of 1e308 and 1e-300 m. None gives a cloud; each is
    // logged with its reason and the stereo status is an ERROR, and a good frame still works.
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let frame = |l, r, li, ri| feed(&bus, l, r, li, ri);
    type Spoil = Box<dyn Fn(&mut Image, &mut CameraInfo, &mut CameraInfo)>;
    let spoilt: Vec<(&str, Spoil)> = vec![
        (
            "the right 240x320",
            Box::new(|r, _, ri| {
                (r.width, r.height, r.step) = (240, 320, 240 * 3);
                (ri.width, ri.height) = (240, 320);
            }),
        ),
        ("K[0] = NaN", Box::new(|_, li, _| li.K[0] = f64::NAN)),
        ("P[5] = inf", Box::new(|_, _, ri| ri.P[5] = f64::INFINITY)),
        ("no plausible baseline", Box::new(|_, _, ri| ri.P[3] = -1e308)),
        ("no plausible baseline", Box::new(|_, _, ri| ri.P[3] = -1e-300)),
    ];
    for (k, (want, spoil)) in spoilt.iter().enumerate() {
        let (l, mut r, mut li, mut ri, _) = pair(6.0 + k as f64 * 0.1);
        spoil(&mut r, &mut li, &mut ri);
        frame(l, r, li, ri);
        assert!(bus.logs().iter().any(|(_, m)| m.contains(want)), "{want}: {:?}", bus.logs());
        let status = bus.published::<RosString>(TOPIC_STATUS);
        assert!(
            status.last().unwrap().data.starts_with("ERROR: ") && status.last().unwrap().data.contains(want),
            "{status:?}"
        );
    }
    assert!(bus.published::<PointCloud2>(TOPIC_POINTS).is_empty());
    let (l, r, li, ri, _) = pair(7.0);
    frame(l, r, li, ri);
    assert_eq!(bus.published::<PointCloud2>(TOPIC_POINTS).len(), 1);
    assert!(bus.published::<RosString>(TOPIC_STATUS).last().unwrap().data.starts_with("OK: "));
}

#[test]
fn a_frame_without_depth_is_no_ok() {
    // A pair of flat grey images (a lens cap on both): well-formed, matched, no depth anywhere.
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let (mut l, mut r, li, ri, _) = pair(5.0);
    l.data.iter_mut().for_each(|b| *b = 90);
    r.data.iter_mut().for_each(|b| *b = 90);
    feed(&bus, l, r, li, ri);
    let status = bus.published::<RosString>(TOPIC_STATUS);
    assert!(status[0].data.starts_with("WARN: no pixel has depth"), "{status:?}");
}

#[test]
fn lone_images_and_frames_of_no_time_are_counted_and_a_good_frame_still_goes_through() {
    // #39: a flood of lone left images was dropped with no word, and a frame stamped 0 was
    // matched and its cloud stamped with the current time.
    let bus = MemoryBus::new();
    let _s = node(&bus);
    let (l, ..) = pair(5.0);
    for k in 0..40 {
        let mut lone = l.clone();
        lone.header.stamp = rosrust::Time::from_nanos(1_000_000_000 + k * 10_000_000);
        bus.inject(TOPIC_LEFT_IMAGE, lone);
    }
    let (mut l0, mut r0, mut li0, mut ri0, _) = pair(6.0);
    for stamp in [&mut l0.header.stamp, &mut r0.header.stamp, &mut li0.header.stamp, &mut ri0.header.stamp] {
        *stamp = rosrust::Time::default();
    }
    feed(&bus, l0, r0, li0, ri0);
    assert!(bus.published::<PointCloud2>(TOPIC_POINTS).is_empty(), "nothing of no time is matched");
    let (l, r, li, ri, _) = pair(7.0);
    feed(&bus, l, r, li, ri);
    let clouds = bus.published::<PointCloud2>(TOPIC_POINTS);
    assert_eq!(clouds.len(), 1);
    assert_eq!(clouds[0].header.stamp, rosrust::Time::from_nanos(7_000_000_000), "the cloud keeps its pair's stamp");
    let status = bus.published::<RosString>(TOPIC_STATUS).pop().unwrap().data;
    // Of 40 lone images, the newest 3 still wait for their partners beside the good frame.
    assert!(
        status.starts_with("OK: ") && status.ends_with("[since start: parts_refused 4, unpaired_frames 37]"),
        "{status}"
    );
    let logs: Vec<String> = bus.logs().into_iter().map(|(_, l)| l).collect();
    let unpaired = logs
        .iter()
        .filter(|l| l.contains("unpaired: right image, left camera_info, right camera_info never came"))
        .count();
    assert_eq!(unpaired, 2, "logged once before the stamp-0 fault and once after, not 37 times: {logs:#?}");
    assert!(logs.iter().any(|l| l.starts_with("dropping a part: stamped 0")), "{logs:#?}");
}

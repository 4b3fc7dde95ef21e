//! `terrain_classifier`'s unit tests: the node on the in-memory bus, no master.

use super::*;
use terrain_gpu::ComputeChoice;
use terrain_learn::model::default_classes;
use terrain_learn::training_samples::Samples;
use terrain_ros::params::Params;
use terrain_ros::MemoryBus;

/// 96x64: left half green "grass", right half grey "gravel"... labelled 1 and 2.
fn picture() -> (Vec<u8>, Vec<u8>) {
    let (w, h) = (96, 64);
    let mut rgb = Vec::new();
    let mut mask = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let n = ((x * 7 + y * 13) % 17) as u8 * 3;
            rgb.extend_from_slice(&if x < w / 2 { [40 + n, 140 + n, 30] } else { [150 + n, 150 + n, 150 + n] });
            if y % 8 == 4 && (x % 48) > 8 && (x % 48) < 40 {
                mask[y * w + x] = if x < w / 2 { 1 } else { 2 };
            }
        }
    }
    (rgb, mask)
}

fn model_json(bb: &dyn backbone::Backbone) -> String {
    let (rgb, mask) = picture();
    let mut s = Samples::default();
    s.add_frame(&FrameFeatures::describe(bb, &terrain_learn::Recipe::default(), &rgb, 96, 64), &mask, 1000);
    String::from_utf8(Model::fit(bb, &s, default_classes(), None).unwrap().to_bytes()).unwrap()
}

fn params() -> ClassifierParams {
    let unset = std::collections::HashMap::new();
    let mut p = Params::new(&unset);
    let c = ClassifierParams::read(&mut p);
    p.finish().unwrap();
    c
}

fn status(bus: &MemoryBus) -> Vec<String> {
    bus.published::<RosString>(TOPIC_STATUS).into_iter().map(|s| s.data).collect()
}

/// W x H in thirds: green "grass" and brown "mud" (both taught), and a blue-grey surface
/// nobody taught. Thirds wider than the backbone's receptive field (147 px), so each third's
/// features are its own.
const W: usize = 480;
const H: usize = 128;
const THIRD: usize = W / 3;

fn thirds() -> Vec<u8> {
    let mut rgb = Vec::new();
    for y in 0..H {
        for x in 0..W {
            let n = ((x * 7 + y * 13) % 17) as u8 * 3;
            rgb.extend_from_slice(&match x / THIRD {
                0 => [40 + n, 140 + n, 30],
                1 => [120 + n, 80 + n, 40],
                _ => [90 + n, 110 + n, 170 + n],
            });
        }
    }
    rgb
}

#[test]
fn a_start_up_model_that_cannot_run_is_reported_and_a_push_still_works() {
    let dir = std::env::temp_dir().join(format!("terrain_nav_classifier_start_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Trained on the frame shrunk twice: another feature space than this node's backbone.
    let half = backbone::by_name("efficientnet-lite0/2", &backbone::default_weights()).unwrap();
    let full = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
    let wrong = dir.join("half.json");
    std::fs::write(&wrong, model_json(half.as_ref())).unwrap();
    for (path, why) in [
        (wrong.clone(), "model was trained on backbone efficientnet-lite0/2"),
        (dir.join("missing.json"), "No such file"),
    ] {
        let bus = MemoryBus::new();
        let _subs = start(
            &bus,
            ClassifierParams { model_path: path.display().to_string(), device: ComputeChoice::Cpu, ..params() },
        )
        .unwrap();
        let s = status(&bus);
        assert!(
            s.len() == 1
                && s[0].starts_with(&format!("ERROR: ~model_path {} not loaded: ", path.display()))
                && s[0].contains(why)
                && s[0].ends_with("waiting for a push on ~model"),
            "{s:?}"
        );
        bus.inject(TOPIC_MODEL, RosString { data: model_json(full.as_ref()) });
        bus.spin();
        assert!(status(&bus).last().unwrap().starts_with("OK: loaded model "), "{:?}", status(&bus));
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn device_param_is_validated_and_the_chosen_path_is_logged() {
    use terrain_ros::params::ParamValue;
    let set = std::collections::HashMap::from([("device".to_string(), ParamValue::Str("cuda".into()))]);
    let mut p = Params::new(&set);
    ClassifierParams::read(&mut p);
    let err = p.finish().unwrap_err().to_string();
    assert!(err.contains("~device \"cuda\": expected cpu, gpu or auto"), "{err}");
    // auto (the default) starts on whatever this machine has, and says which path it took.
    let bus = MemoryBus::new();
    let _subs = start(&bus, params()).unwrap();
    assert!(bus.logs().iter().any(|(_, l)| l.starts_with("labelling on the")), "{:?}", bus.logs());
}

#[test]
fn stereo_self_labels_teach_what_strokes_did_not_and_defer_to_them() {
    let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
    let rgb = thirds();
    let mut mask = vec![0u8; W * H];
    for y in (8..H - 8).step_by(8) {
        for x in (16..2 * THIRD - 16).filter(|x| (x % THIRD) > 16 && (x % THIRD) < THIRD - 16) {
            mask[y * W + x] = if x < THIRD { 1 } else { 2 };
        }
    }
    let mut s = Samples::default();
    s.add_frame(&FrameFeatures::describe(bb.as_ref(), &terrain_learn::Recipe::default(), &rgb, W, H), &mask, 1000);
    let model = Model::fit(bb.as_ref(), &s, default_classes(), None).unwrap();
    let json = String::from_utf8(model.to_bytes()).unwrap();
    // What the human model makes of the untaught blue third (its guess: strokes never said):
    // stereo will say the opposite.
    let human = classify(&model, &FrameFeatures::describe(bb.as_ref(), &model.recipe, &rgb, W, H), Abstain::default());
    let blue_drivable =
        (0..H).flat_map(|y| (2 * THIRD..W).map(move |x| y * W + x)).filter(|&k| human.label[k] == 1).count() as f64
            / (H * THIRD) as f64;
    let (blue_height, blue_label) = if blue_drivable > 0.5 { (0.5, 2u8) } else { (0.0, 1u8) };

    let bus = MemoryBus::new();
    let set = std::collections::HashMap::from([
        ("self_labels".to_string(), terrain_ros::params::ParamValue::Bool(true)),
        ("self_label_every".to_string(), terrain_ros::params::ParamValue::Int(1)),
    ]);
    let mut p = Params::new(&set);
    let params = ClassifierParams::read(&mut p);
    p.finish().unwrap();
    let _subs = start(&bus, params).unwrap();
    bus.inject(TOPIC_MODEL, RosString { data: json });
    let (f, cx, cy) = (200.0, W as f64 / 2.0, H as f64 / 2.0);
    let mut info = CameraInfo { width: W as u32, height: H as u32, ..Default::default() };
    info.P = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    bus.inject(TOPIC_CAMERA_INFO, info);
    // Stereo says: the green third stands 50 cm high (against the human's word), and the
    // untaught blue third is the opposite of the human model's guess.
    let (mut pts, mut heights) = (Vec::new(), Vec::new());
    for v in (0..H).step_by(2) {
        for u in (0..W).step_by(2).filter(|u| !(THIRD..2 * THIRD).contains(u)) {
            pts.push(terrain_core::Point3f::new(
                ((u as f64 - cx) * 3.0 / f) as f32,
                ((v as f64 - cy) * 3.0 / f) as f32,
                3.0,
            ));
            heights.push(if u < THIRD { 0.5 } else { blue_height });
        }
    }
    let n = pts.len();
    let header =
        terrain_ros::msgs::std_msgs::Header { stamp: rosrust::Time::from_nanos(5_000_000_000), ..Default::default() };
    let cloud = terrain_ros::msg_convert::labelled_cloud_msg(
        &terrain_core::PointCloud { points: pts, ..Default::default() },
        &heights,
        &vec![1; n],
        header.clone(),
    );
    let img = Image {
        header: header.clone(),
        width: W as u32,
        height: H as u32,
        encoding: "rgb8".into(),
        step: (W * 3) as u32,
        data: rgb,
        ..Default::default()
    };
    bus.inject(TOPIC_IMAGE, img.clone());
    bus.inject(TOPIC_LABELLED, cloud);
    bus.spin();
    let before = bus.published::<Image>(TOPIC_LABELS).pop().unwrap();
    let floats = |im: Image| im.data.chunks(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect::<Vec<f32>>();
    let (conf, nov) = (
        floats(bus.published::<Image>(TOPIC_CONFIDENCE).pop().unwrap()),
        floats(bus.published::<Image>(TOPIC_NOVELTY).pop().unwrap()),
    );
    let sure: Vec<usize> =
        (0..H).flat_map(|y| (0..THIRD).map(move |x| y * W + x)).filter(|&k| conf[k] >= 0.8 && nov[k] <= 1.5).collect();
    let info = bus.published::<RosString>(TOPIC_MODEL_INFO).pop().unwrap().data;
    assert!(info.contains("+self1") && info.contains("deferred to human teaching"), "{info}");
    bus.inject(
        TOPIC_IMAGE,
        Image {
            header: terrain_ros::msgs::std_msgs::Header { stamp: rosrust::Time::from_nanos(5_100_000_000), ..header },
            ..img
        },
    );
    bus.spin();
    let after = bus.published::<Image>(TOPIC_LABELS).pop().unwrap();
    let frac = |im: &Image, third: usize, id: u8| {
        (0..H)
            .flat_map(|y| (third * THIRD..(third + 1) * THIRD).map(move |x| y * W + x))
            .filter(|&k| im.data[k] == id)
            .count() as f64
            / (H * THIRD) as f64
    };
    let sure_kept = sure.iter().filter(|&&k| after.data[k] == 1).count() as f64 / sure.len().max(1) as f64;
    eprintln!(
        "{info}\nblue third as stereo says ({blue_label}) before {:.3} after {:.3}; green third drivable before {:.3} after {:.3}, where the human model was sure ({} px) {sure_kept:.3}",
        frac(&before, 2, blue_label), frac(&after, 2, blue_label), frac(&before, 0, 1), frac(&after, 0, 1), sure.len()
    );
    // Measured 2026-12-13 (the paper's recipe, which guessed the blue third an obstacle):
    // blue drivable 0.008 -> 1.000; green where the human model was sure 0.996 kept drivable
    // (the rest of the green third, image borders where the backbone sees padding and the
    // human model is unsure, stereo may teach: 0.755 of it overall).
    assert!(
        frac(&before, 2, blue_label) < 0.1 && frac(&after, 2, blue_label) > 0.9,
        "stereo teaches the untaught blue third what the human model could only guess"
    );
    assert!(
        sure.len() > H * THIRD / 2 && sure_kept > 0.99,
        "where the human model was sure, its grass stays drivable against stereo's word"
    );
    assert!(frac(&after, 1, 2) > 0.95, "and the human's mud stays an obstacle");
}

#[test]
fn push_swap_reject_and_label() {
    let bus = MemoryBus::new();
    let _subs = start(&bus, params()).unwrap();
    let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
    let (rgb, _) = picture();
    let header =
        terrain_ros::msgs::std_msgs::Header { stamp: rosrust::Time::from_nanos(1_000_000_000), ..Default::default() };
    let img =
        Image { header, width: 96, height: 64, encoding: "rgb8".into(), step: 96 * 3, data: rgb, ..Default::default() };

    bus.inject(TOPIC_IMAGE, img.clone());
    bus.spin();
    assert_eq!(status(&bus).last().unwrap(), "WARN: no model: push one on ~model");

    bus.inject(TOPIC_MODEL, RosString { data: "{ not a model".into() });
    bus.spin();
    assert!(
        status(&bus).last().unwrap().starts_with("ERROR: rejected pushed model ")
            && status(&bus).last().unwrap().ends_with("no model yet")
    );

    let json = model_json(bb.as_ref());
    bus.inject(TOPIC_MODEL, RosString { data: json.clone() });
    bus.spin();
    let info = bus.published::<RosString>(TOPIC_MODEL_INFO);
    let version = &sha256_hex(json.as_bytes())[..16];
    assert!(
        info.last()
            .unwrap()
            .data
            .starts_with(&format!("model {version} backbone efficientnet-lite0 classes 1:drivable:0,2:obstacle:100")),
        "{info:?}"
    );

    bus.inject(TOPIC_IMAGE, img.clone());
    bus.spin();
    let labels = bus.published::<Image>(TOPIC_LABELS);
    assert_eq!((labels[0].width, labels[0].height, labels[0].encoding.as_str()), (96, 64, "mono8"));
    let left = labels[0].data[32 * 96 + 10];
    let right = labels[0].data[32 * 96 + 85];
    assert_eq!((left, right), (1, 2), "grass half drivable, grey half obstacle");
    let cost = &bus.published::<Image>(TOPIC_COST)[0];
    assert_eq!(
        (cost.encoding.as_str(), cost.data[32 * 96 + 10], cost.data[32 * 96 + 85]),
        ("mono8", 0, 100),
        "the classes' costs"
    );
    assert_eq!(bus.published::<Image>(TOPIC_OVERLAY)[0].data.len(), 96 * 64 * 3);
    assert_eq!(bus.published::<Image>(TOPIC_NOVELTY)[0].data.len(), 96 * 64 * 4);

    // A model from another backbone's weights is rejected; the running one stays.
    let mut other: serde_json::Value = serde_json::from_str(&json).unwrap();
    other["backbone"]["weights_sha256"] = "ab".repeat(32).into();
    bus.inject(TOPIC_MODEL, RosString { data: other.to_string() });
    bus.spin();
    assert!(status(&bus).last().unwrap().contains(&format!("keeping model {version}")), "{:?}", status(&bus));
    assert_eq!(bus.published::<RosString>(TOPIC_MODEL_INFO).len(), 1, "the running model did not change");

    // Wrong encoding: an error, and the node keeps labelling good images.
    bus.inject(TOPIC_IMAGE, Image { encoding: "yuv422".into(), ..img.clone() });
    bus.inject(TOPIC_IMAGE, img.clone());
    bus.spin();
    let s = status(&bus);
    assert!(s[s.len() - 2].starts_with("ERROR: bad image: image encoding \"yuv422\""), "{s:?}");
    assert!(s[s.len() - 1].starts_with("OK: labelled 96x64"), "{s:?}");
    assert_eq!(bus.published::<Image>(TOPIC_LABELS).len(), 2);

    // Images of no pixels (0x480, 0x0) or too few (1x64: the fuzzer's, which panicked a
    // downscaled backbone): an error each, and the node keeps labelling; 16x16 is labelled.
    bus.inject(TOPIC_IMAGE, Image { width: 0, step: 0, data: vec![], ..img.clone() });
    bus.inject(TOPIC_IMAGE, Image { width: 0, height: 0, step: 0, data: vec![], ..img.clone() });
    bus.inject(TOPIC_IMAGE, Image { width: 1, step: 3, data: vec![7; 3 * 64], ..img.clone() });
    bus.inject(
        TOPIC_IMAGE,
        Image { width: 16, height: 16, step: 48, data: img.data[..48 * 16].to_vec(), ..img.clone() },
    );
    bus.inject(TOPIC_IMAGE, img);
    bus.spin();
    let s = status(&bus);
    assert!(s[s.len() - 5].starts_with("ERROR: bad image: image 0x64 has no pixels"), "{s:?}");
    assert!(s[s.len() - 4].starts_with("ERROR: bad image: image 0x0 has no pixels"), "{s:?}");
    assert!(s[s.len() - 3].starts_with("ERROR: bad image: image 1x64 is smaller than the 16x16 pixels"), "{s:?}");
    // Labelled (its crop of the picture's top rows was never stroked: untaught, so a WARN).
    assert!(s[s.len() - 2].contains("labelled 16x16 in"), "{s:?}");
    assert!(s[s.len() - 1].starts_with("OK: labelled 96x64"), "{s:?}");
    assert_eq!(bus.published::<Image>(TOPIC_LABELS).len(), 4);
}

#[test]
fn a_frame_with_no_pixel_labelled_is_no_ok() {
    // #39: every pixel untaught (a novelty threshold no pixel is under) gives no class
    // anywhere: said as a WARN, not "OK: labelled"; #36: each pixel's label is untaught's own
    // id and its cost the cost image's untaught value.
    let bus = MemoryBus::new();
    let mut p = params();
    p.untaught_novelty = -1.0; // below every novelty (0 would mean the model's own)
    let _subs = start(&bus, p).unwrap();
    let bb = backbone::by_name("efficientnet-lite0", &backbone::default_weights()).unwrap();
    bus.inject(TOPIC_MODEL, RosString { data: model_json(bb.as_ref()) });
    let (rgb, _) = picture();
    let header =
        terrain_ros::msgs::std_msgs::Header { stamp: rosrust::Time::from_nanos(1_000_000_000), ..Default::default() };
    bus.inject(
        TOPIC_IMAGE,
        Image { header, width: 96, height: 64, encoding: "rgb8".into(), step: 96 * 3, data: rgb, ..Default::default() },
    );
    bus.spin();
    let labels = bus.published::<Image>(TOPIC_LABELS);
    assert!(labels[0].data.iter().all(|&l| l == UNTAUGHT), "every pixel untaught");
    let cost = bus.published::<Image>(TOPIC_COST);
    assert!(cost[0].data.iter().all(|&c| c == terrain_core::cost::UNTAUGHT_COST_PIXEL), "every cost untaught");
    let s = status(&bus);
    assert!(s.last().unwrap().starts_with("WARN: no pixel labelled: all untaught or unsure (labelled 96x64"), "{s:?}");
}

#[test]
fn image_queue_param_is_one_frame_unless_set_and_is_validated() {
    use terrain_ros::params::ParamValue;
    assert_eq!(params().image_queue, 1, "by default the newest frame wins");
    let read = |v: i64| {
        let set = std::collections::HashMap::from([("image_queue".to_string(), ParamValue::Int(v))]);
        let mut p = Params::new(&set);
        let c = ClassifierParams::read(&mut p);
        p.finish().map(|_| c.image_queue).map_err(|e| e.to_string())
    };
    assert_eq!(read(2), Ok(2));
    let err = read(0).unwrap_err();
    assert!(err.contains("~image_queue"), "{err}");
}

//! The shipped sample: the simulator's default drive, generated on first use (setup does it) into
//! `data/generated/`, the embedded default of the demo and the replay tests.

use anyhow::Result;
use std::path::{Path, PathBuf};
use terrain_sim::{simulate, SimConfig};

pub const SAMPLE_NAME: &str = "sample";

/// `<repo>/data/generated`, from this crate's location (tests and the demo run from anywhere).
pub fn generated_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/generated")
}

/// Paths of the sample bag and its truth folder, simulating them first if either is missing.
pub fn ensure_sample(mut progress: impl FnMut(usize, usize)) -> Result<(PathBuf, PathBuf)> {
    let dir = generated_dir();
    let bag = dir.join(format!("{SAMPLE_NAME}.bag"));
    let truth = dir.join(format!("{SAMPLE_NAME}_truth"));
    if !bag.exists() || !terrain_sim::truth::is_current(&truth) {
        simulate(&SimConfig::default(), &dir, SAMPLE_NAME, &mut progress)?;
    }
    Ok((bag.canonicalize()?, truth.canonicalize()?))
}

/// The frame of the sample drive the demo and tests teach on (t = 2 s: path, grass, tall grass
/// and a mud puddle in view).
pub const TEACH_FRAME: usize = 20;

/// Teaches a model as a person would on the sample: synthetic strokes (≤ 2 % of the pixels,
/// from the truth classes) on the left image of frame `frame` as the bag has it.
pub fn teach_model(bag: &Path, truth: &terrain_sim::truth::TruthSet, frame: usize) -> Result<terrain_learn::Model> {
    teach_model_on(bag, truth, frame, "efficientnet-lite0")
}

/// [`teach_model`] on the features of the backbone named `backbone` (with its shipped weights).
pub fn teach_model_on(
    bag: &Path,
    truth: &terrain_sim::truth::TruthSet,
    frame: usize,
    backbone: &str,
) -> Result<terrain_learn::Model> {
    let bb = terrain_features::backbone::by_name(backbone, &terrain_features::backbone::default_weights_for(backbone))?;
    teach_model_with_backbone(
        bb.as_ref(),
        bag,
        truth,
        frame,
        terrain_sim::teacher_strokes::teach_label,
        terrain_learn::model::default_classes(),
    )
}

/// The path-following teacher of the paper's §5.2.2: the gravel path is drivable, grass beside
/// it (short and tall, which stereo cannot tell from the path) is costly but passable, mud and
/// raised things are obstacles.
pub fn teach_path_model(
    bag: &Path,
    truth: &terrain_sim::truth::TruthSet,
    frame: usize,
) -> Result<terrain_learn::Model> {
    use terrain_learn::model::ClassInfo;
    use terrain_sim::scene::Class;
    let label = |c: u8| match Class::ALL.get(c as usize)? {
        Class::None => None,
        Class::Gravel => Some(1),
        Class::ShortGrass | Class::TallGrass => Some(2),
        _ => Some(3),
    };
    let classes = vec![
        ClassInfo { id: 1, name: "path".into(), cost: 0 },
        ClassInfo { id: 2, name: "grass".into(), cost: PATH_MODEL_GRASS_COST },
        ClassInfo { id: 3, name: "obstacle".into(), cost: 100 },
    ];
    teach_model_with(bag, truth, frame, label, classes)
}

/// The grass class's cost in [`teach_path_model`]: high enough that the planner keeps to the
/// path, low enough that it may leave it to get round mud on it.
pub const PATH_MODEL_GRASS_COST: u8 = 70;

/// Teaches `classes` from strokes painted by `label_of` (a truth class → mask value).
pub fn teach_model_with(
    bag: &Path,
    truth: &terrain_sim::truth::TruthSet,
    frame: usize,
    label_of: impl Fn(u8) -> Option<u8>,
    classes: Vec<terrain_learn::model::ClassInfo>,
) -> Result<terrain_learn::Model> {
    let backbone =
        terrain_features::backbone::EfficientNetFeatures::load(&terrain_features::backbone::default_weights())?;
    teach_model_with_backbone(&backbone, bag, truth, frame, label_of, classes)
}

fn teach_model_with_backbone(
    backbone: &dyn terrain_features::backbone::Backbone,
    bag: &Path,
    truth: &terrain_sim::truth::TruthSet,
    frame: usize,
    label_of: impl Fn(u8) -> Option<u8>,
    classes: Vec<terrain_learn::model::ClassInfo>,
) -> Result<terrain_learn::Model> {
    use terrain_ros::msgs::sensor_msgs::Image;
    let stamp = truth.stamp(frame);
    let mut rgb = None;
    for m in terrain_bag::BagReader::open(bag)? {
        let m = m?;
        if m.topic == terrain_sim::topics::LEFT_IMAGE && m.time == stamp {
            let img: Image = terrain_ros::msg_convert::decode(&m.data)?;
            rgb = Some(terrain_ros::msg_convert::rgb_from_image(&img)?);
            break;
        }
    }
    let Some((w, h, rgb)) = rgb else { anyhow::bail!("{} has no left image at frame {frame}", bag.display()) };
    let mask = terrain_sim::teacher_strokes::strokes_labelled(&truth.class(frame)?, w, 0.02, 12345, label_of);
    let mut samples = terrain_learn::Samples::default();
    let taught = terrain_learn::FrameFeatures::describe(backbone, &terrain_learn::Recipe::default(), &rgb, w, h);
    samples.add_frame(&taught, &mask, 5000);
    let mut model = terrain_learn::Model::fit(backbone, &samples, classes, None)?;
    model.calibrate_untaught(&[&taught]);
    Ok(model)
}

/// A goal for the sample drive: the first spot on the path centre line beyond where the drive
/// ends with clear gravel for 1 m around it (no mud, nothing raised within 1.5 m), in odom [m].
/// The robot starts about 11 m from it, so it enters the 15 m map part way through the drive.
pub fn sample_goal() -> (f64, f64) {
    goal_for(&terrain_sim::SimConfig::default())
}

/// [`sample_goal`]'s rule for any simulated drive: past the end of its path, clear of obstacles and
/// mud. `cfg` is the drive's (a truth folder's `scene.json` holds it).
pub fn goal_for(cfg: &terrain_sim::SimConfig) -> (f64, f64) {
    use terrain_sim::scene::{Class, Scene};
    let length = cfg.speed_mps * cfg.duration_s;
    let scene = Scene::generate(cfg.seed, length);
    let clear = |x: f64, y: f64| {
        let ring = (0..16).flat_map(|k| {
            [0.5, 1.0].map(|r| {
                (
                    x + r * (k as f64 * std::f64::consts::FRAC_PI_8).cos(),
                    y + r * (k as f64 * std::f64::consts::FRAC_PI_8).sin(),
                )
            })
        });
        scene.obstacles.iter().all(|o| (o.x_m - x).hypot(o.y_m - y) > 1.5)
            && std::iter::once((x, y)).chain(ring).all(|(a, b)| scene.ground_class(a, b) != Class::Mud)
    };
    let x = (0..40)
        .map(|k| length + 0.5 + k as f64 * 0.1)
        .find(|&x| clear(x, scene.path_center_y(x)))
        .unwrap_or(length + 0.5);
    let p = cfg.odom_from_ground() * nalgebra::Point3::new(x, scene.path_center_y(x), 0.0);
    (p.x, p.y)
}

//! The paper's fused map on the simulator without ROS: every second of the drive, stereo (block
//! matching → Hough plane → heights) and the classifier taught on one frame are projected into
//! one odom grid and fused by the paper's rule, then compared with the top-down truth map.
//! Scenarios (a) tall grass: stereo alone calls it an obstacle, teaching makes it drivable;
//! (b) flat mud: stereo alone drivable, teaching makes it an obstacle.

use terrain_core::cost::{FREE, LETHAL, UNKNOWN};
use terrain_features::backbone::{default_weights, EfficientNetFeatures};
use terrain_geometry::ground::heights;
use terrain_geometry::stereo::{cloud_from_disparity, disparity, grey, SgbmParams};
use terrain_geometry::{GroundParams, GroundPlane};
use terrain_learn::classify::{classify, Abstain, UNKNOWN as NO_LABEL, UNTAUGHT};
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};
use terrain_map::fusion::{stereo_only, ClassifierVote, FusionParams};
use terrain_map::project::{add_classifier_votes, add_stereo_points, Placement};
use terrain_map::rolling_grid::RollingGrid;
use terrain_replay::sample;
use terrain_sim::render::render;
use terrain_sim::scene::{Class, Scene};
use terrain_sim::truth::TruthSet;
use terrain_sim::{ground_from_base, SimConfig};

#[test]
fn fused_map_against_the_truth_map() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let stereo = cfg.stereo();
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let backbone = EfficientNetFeatures::load(&default_weights()).unwrap();
    let left_at = |t: f64| ground_from_base(&scene, &cfg, t) * cfg.base_from_camera() * cfg.camera_from_optical(false);
    // Teach on t = 2 s, as the other tests.
    let teach = render(&scene, &stereo.left, &left_at(2.0), cfg.seed);
    let mask = terrain_sim::teacher_strokes::strokes(&teach.class, w, 0.02, 12345);
    let mut samples = Samples::default();
    samples.add_frame(&FrameFeatures::describe(&backbone, &Recipe::default(), &teach.rgb, w, h), &mask, 5000);
    let model = Model::fit(&backbone, &samples, default_classes(), None).unwrap();

    let params = FusionParams::default();
    let mut grid = RollingGrid::new(40.0, 0.05, 9.0, 0.0);
    let odom_from_g = cfg.odom_from_ground();
    let mut positions = Vec::new();
    let mut prior = None;
    for t in (0..=20).map(|s| s as f64) {
        let g_from_left = left_at(t);
        let odom_from_left = odom_from_g * g_from_left;
        positions.push((odom_from_left.translation.x, odom_from_left.translation.y));
        let right = g_from_left * cfg.camera_from_optical(false).inverse() * cfg.camera_from_optical(true);
        let (l, r) =
            (render(&scene, &stereo.left, &g_from_left, cfg.seed), render(&scene, &stereo.left, &right, cfg.seed));
        let d = disparity(&grey(&l.rgb), &grey(&r.rgb), cfg.width, cfg.height, &SgbmParams::default()).unwrap();
        let cloud = cloud_from_disparity(&d, &stereo, 8.0);
        let ground =
            GroundPlane::fit(&cloud, &GroundParams::for_camera_pitch(cfg.camera_pitch_deg), prior.as_ref()).unwrap();
        let hs = heights(&cloud, &ground);
        add_stereo_points(&mut grid, &odom_from_left, &cloud.points, &hs, f64::INFINITY);
        let labels =
            classify(&model, &FrameFeatures::describe(&backbone, &model.recipe, &l.rgb, w, h), Abstain::default());
        let depth: Vec<f32> = d
            .iter()
            .map(|&disp| if disp > 0.0 { (stereo.left.fx * stereo.baseline_m) as f32 / disp } else { f32::NAN })
            .collect();
        let place = Placement {
            camera: &stereo.left,
            ground_normal: ground.normal,
            ground_d: ground.height_m,
            depth_m: Some(&depth),
        };
        add_classifier_votes(&mut grid, &odom_from_left, &place, 2, 12.0, |u, v| {
            let k = v * w + u;
            let id = labels.label[k];
            match id {
                NO_LABEL => None,
                UNTAUGHT => Some(ClassifierVote::untaught(labels.confidence[k])),
                id => Some(ClassifierVote::class(model.class(id).unwrap().cost, labels.confidence[k])),
            }
        });
        prior = Some(ground);
    }
    let (costs, decisions) = grid.costs(&params);
    let inflated = terrain_map::inflate::inflate(&costs, &grid.geometry, &Default::default());

    // The truth map (odom, row 0 at the top = max y).
    let truth = TruthSet::open(&sample::ensure_sample(|_, _| {}).unwrap().1).unwrap();
    let m = &truth.meta["map"];
    let (res, mw, mh) = (
        m["resolution_m"].as_f64().unwrap(),
        m["width"].as_u64().unwrap() as usize,
        m["height"].as_u64().unwrap() as usize,
    );
    let (ox, oy) = (m["origin_x_m"].as_f64().unwrap(), m["origin_y_m"].as_f64().unwrap());
    let dir = truth_dir();
    let tclass = image::open(dir.join("map_class.png")).unwrap().to_luma8().into_raw();
    let theight = image::open(dir.join("map_height_mm.png")).unwrap().to_luma16().into_raw();
    let near = |x: f64, y: f64| positions.iter().any(|&(px, py)| (px - x).hypot(py - y) <= 6.0);
    let (mut obst, mut obst_lethal, mut obst_unknown) = (0, 0, 0);
    let (mut grass, mut grass_free, mut grass_stereo_lethal, mut grass_passable) = (0, 0, 0, 0);
    let mut grass_why = std::collections::BTreeMap::new();
    let (mut mud, mut mud_lethal, mut mud_stereo_free) = (0, 0, 0);
    for row in 0..mh {
        for col in 0..mw {
            let (x, y) = (ox + (col as f64 + 0.5) * res, oy + ((mh - 1 - row) as f64 + 0.5) * res);
            let k = row * mw + col;
            let Some(i) = grid.geometry.cell_of(x, y) else { continue };
            if !near(x, y) {
                continue;
            }
            let (c, hm) = (tclass[k], theight[k] as f32 / 1000.0);
            let raised =
                matches!(Class::ALL[c as usize], Class::Box | Class::Rock | Class::Post | Class::Bush) && hm > 0.15;
            if raised || c == Class::Mud as u8 {
                obst += 1;
                obst_unknown += (costs[i] == UNKNOWN) as usize;
                obst_lethal += (costs[i] == LETHAL) as usize;
            }
            if costs[i] == UNKNOWN {
                continue;
            }
            if c == Class::TallGrass as u8 {
                grass += 1;
                grass_free += (costs[i] == FREE) as usize;
                grass_passable += (inflated[i] < terrain_core::cost::INSCRIBED) as usize;
                *grass_why.entry(format!("{:?}:{}", decisions[i], costs[i])).or_insert(0usize) += 1;
                grass_stereo_lethal += (stereo_only(&grid.cells[i], &params) == LETHAL) as usize;
            } else if c == Class::Mud as u8 {
                mud += 1;
                mud_lethal += (costs[i] == LETHAL) as usize;
                mud_stereo_free += (stereo_only(&grid.cells[i], &params) == FREE) as usize;
            }
        }
    }
    let frac = |a: usize, b: usize| a as f64 / b.max(1) as f64;
    let seen = obst - obst_unknown;
    eprintln!("tall grass passable after inflation {:.3}; decisions {grass_why:?}", frac(grass_passable, grass));
    eprintln!(
        "obstacle cells within 6 m: {obst}, seen {seen}, lethal {:.3} of seen; tall grass: fused free {:.3}, stereo-only lethal {:.3} of {grass}; mud: fused lethal {:.3}, stereo-only free {:.3} of {mud}",
        frac(obst_lethal, seen),
        frac(grass_free, grass),
        frac(grass_stereo_lethal, grass),
        frac(mud_lethal, mud),
        frac(mud_stereo_free, mud)
    );
    // Measured 2026-12-13 (nearest-view evidence, lone high cells not overriding): 0.892 of
    // seen obstacle cells lethal (mud edges are most of the rest); tall grass: stereo alone
    // lethal in 0.836, fused drivable in 0.931 (0.625 passable once specks over the override
    // are inflated); mud: stereo alone drivable in 0.887, fused lethal in 0.879. The same
    // through the ROS graph: tests/navigation_replay.rs.
    assert!(
        seen > 1000 && frac(obst_lethal, seen) >= 0.85,
        "lethal {:.3} of {seen} seen obstacle cells",
        frac(obst_lethal, seen)
    );
    assert!(grass > 1000 && frac(grass_stereo_lethal, grass) > 0.8, "stereo alone calls tall grass an obstacle");
    assert!(
        frac(grass_free, grass) > 0.75,
        "teaching makes tall grass drivable in {:.3} of its cells",
        frac(grass_free, grass)
    );
    assert!(mud > 1000 && frac(mud_stereo_free, mud) > 0.7, "stereo alone calls flat mud drivable");
    assert!(
        frac(mud_lethal, mud) > 0.85,
        "teaching makes mud an obstacle in {:.3} of its cells",
        frac(mud_lethal, mud)
    );
}

fn truth_dir() -> std::path::PathBuf {
    sample::ensure_sample(|_, _| {}).unwrap().1
}

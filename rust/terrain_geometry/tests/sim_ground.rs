//! The ground plane, heights and labels against the simulator's exact truth: render a stereo
//! pair, run SGBM, fit the plane by Hough, and compare with the scene.

use nalgebra::{Point3, Vector3};
use terrain_geometry::ground::{heights, label, HeightLabel};
use terrain_geometry::stereo::{cloud_from_disparity, disparity, grey, SgbmParams};
use terrain_geometry::{GroundParams, GroundPlane};
use terrain_sim::render::render;
use terrain_sim::scene::{Class, Scene};
use terrain_sim::{ground_from_base, SimConfig};

struct Frame {
    cloud: terrain_core::PointCloud,
    truth_normal: Vector3<f64>,
    truth_height_m: f64,
    /// Per pixel: truth height above ground [m], class, depth [m], and the G-frame point.
    height: Vec<f32>,
    class: Vec<u8>,
    depth: Vec<f32>,
    world: Vec<Point3<f64>>,
}

fn frame(cfg: &SimConfig, scene: &Scene, t: f64) -> Frame {
    let stereo = cfg.stereo();
    let g_from_base = ground_from_base(scene, cfg, t);
    let g_from_left = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(false);
    let g_from_right = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(true);
    let l = render(scene, &stereo.left, &g_from_left, cfg.seed);
    let r = render(scene, &stereo.left, &g_from_right, cfg.seed);
    let disp = disparity(&grey(&l.rgb), &grey(&r.rgb), cfg.width, cfg.height, &SgbmParams::default()).unwrap();
    let cloud = cloud_from_disparity(&disp, &stereo, 15.0);
    let truth_normal = g_from_left.rotation.inverse() * Vector3::z();
    let world = (0..cfg.width * cfg.height)
        .map(|k| {
            let (u, v) = ((k % cfg.width) as f64, (k / cfg.width) as f64);
            g_from_left * Point3::from(stereo.left.ray(u, v) * l.depth_m[k as usize] as f64)
        })
        .collect();
    Frame {
        cloud,
        truth_normal,
        truth_height_m: g_from_left.translation.vector.z,
        height: l.height_m,
        class: l.class,
        depth: l.depth_m,
        world,
    }
}

fn params(cfg: &SimConfig) -> GroundParams {
    GroundParams::for_camera_pitch(cfg.camera_pitch_deg)
}

#[test]
fn plane_within_half_a_degree_and_a_centimetre() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let mut prior = None;
    for t in [0.0, 0.1, 5.0, 12.3, 19.9] {
        let f = frame(&cfg, &scene, t);
        let g = GroundPlane::fit(&f.cloud, &params(&cfg), prior.as_ref()).unwrap();
        let err_deg = g.normal.dot(&f.truth_normal).clamp(-1.0, 1.0).acos().to_degrees();
        eprintln!(
            "t={t}: normal error {err_deg:.3} deg, height {:.4} vs {:.4} m, prior {}",
            g.height_m, f.truth_height_m, g.used_prior
        );
        assert!(err_deg < 0.5, "t={t}: normal off by {err_deg:.3} deg");
        assert!((g.height_m - f.truth_height_m).abs() < 0.01, "t={t}: height {} vs {}", g.height_m, f.truth_height_m);
        prior = Some(g);
    }
    assert!(prior.unwrap().used_prior, "a consistent previous plane should guide the search");
}

#[test]
fn heights_and_labels_match_truth() {
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let (mut near_err, mut missed, mut visible) = (Vec::new(), Vec::new(), 0);
    for t in [0.0, 4.0, 8.0, 12.0, 16.0] {
        let f = frame(&cfg, &scene, t);
        let g = GroundPlane::fit(&f.cloud, &params(&cfg), None).unwrap();
        let h = heights(&f.cloud, &g);
        let w = cfg.width;
        let pixel = |i: usize| {
            let (u, v) = f.cloud.pixel.as_ref().unwrap()[i];
            (v * w + u) as usize
        };
        // Heights of obstacle surfaces 2.5-3.5 m away, per pixel.
        for (i, &hs) in h.iter().enumerate() {
            let k = pixel(i);
            let obstacle = matches!(
                Class::ALL[f.class[k] as usize],
                Class::Box | Class::Rock | Class::Post | Class::Bush | Class::TallGrass
            );
            if obstacle && (2.5..3.5).contains(&f.depth[k]) {
                near_err.push((hs - f.height[k]).abs());
            }
        }
        // Every obstacle over 15 cm in view: its stereo points more than 3 cm above 15 cm are obstacles.
        for ob in scene.obstacles.iter().filter(|o| o.height_m > 0.15 && o.class != Class::TallGrass) {
            let mut n = 0;
            let mut obstacle = 0;
            for (i, &hs) in h.iter().enumerate() {
                let k = pixel(i);
                let p = f.world[k];
                if f.height[k] > 0.18 && (p.x - ob.x_m).hypot(p.y - ob.y_m) < 0.8 && f.depth[k] < 10.0 {
                    n += 1;
                    obstacle += (label(hs, 0.15) == HeightLabel::Obstacle) as usize;
                }
            }
            if n >= 30 {
                visible += 1;
                if (obstacle as f64) < 0.8 * n as f64 {
                    missed.push((t, ob.class, ob.height_m, obstacle, n));
                }
            }
        }
    }
    near_err.sort_by(f32::total_cmp);
    let median = near_err[near_err.len() / 2];
    eprintln!(
        "{} obstacle pixels at 2.5-3.5 m: median height error {:.4} m; {visible} obstacles seen, missed {missed:?}",
        near_err.len(),
        median
    );
    assert!(near_err.len() > 500);
    assert!(median < 0.01, "median obstacle height error at 3 m: {median} m");
    assert!(visible >= 5, "only {visible} obstacles in view");
    assert!(missed.is_empty(), "obstacles over 15 cm not labelled: {missed:?}");
}

/// What `terrain_perception` runs by default: semi-global matching on the half-size pair, the
/// plane from the mount in the sim's tf, the noise-aware band with σd read off the ground.
#[test]
fn the_default_stack_keeps_the_plane_within_a_tenth_of_a_degree() {
    use terrain_geometry::stereo::{cloud_from_matched, match_pair};
    use terrain_geometry::{GroundTracker, Mount, StereoNoise, TrackerParams};
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let stereo = cfg.stereo();
    let mount = Mount::from_pose(&(cfg.base_from_camera() * cfg.camera_from_optical(false)), 0.0);
    let noise = StereoNoise { fb_px_m: stereo.left.fx * stereo.baseline_m, disparity_sigma_px: 0.5 };
    let mut tracker = GroundTracker::new(GroundParams::for_camera_pitch(20.0), TrackerParams::default());
    let (mut worst_deg, mut worst_m) = (0.0f64, 0.0f64);
    for t in [0.0, 0.1, 0.2, 5.0, 12.3, 19.9] {
        let g_from_base = ground_from_base(&scene, &cfg, t);
        let g_from_left = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(false);
        let g_from_right = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(true);
        let l = render(&scene, &stereo.left, &g_from_left, cfg.seed);
        let r = render(&scene, &stereo.left, &g_from_right, cfg.seed);
        let d =
            match_pair(&grey(&l.rgb), &grey(&r.rgb), cfg.width, cfg.height, &SgbmParams::semi_global_half()).unwrap();
        let cloud = cloud_from_matched(&d, &stereo, 15.0);
        let e = tracker.update(&cloud, &mount, Some(noise)).unwrap();
        assert!(e.problem().is_none(), "t={t}: {:?}", e.problem());
        let truth = g_from_left.rotation.inverse() * Vector3::z();
        let err = e.plane.normal.dot(&truth).clamp(-1.0, 1.0).acos().to_degrees();
        eprintln!(
            "t={t}: {err:.3} deg, height {:.4} vs {:.4} m, σd {:?}",
            e.plane.height_m,
            g_from_left.translation.vector.z,
            e.noise.map(|n| n.disparity_sigma_px)
        );
        worst_deg = worst_deg.max(err);
        worst_m = worst_m.max((e.plane.height_m - g_from_left.translation.vector.z).abs());
    }
    assert!(worst_deg <= 0.1 && worst_m <= 0.01, "worst {worst_deg:.3} deg, {worst_m:.4} m");
}

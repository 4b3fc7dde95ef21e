//! Ground plane fit on a 640×480 organized stereo cloud: our Hough vs PCL's RANSAC, measured in
//! the same run on the same clouds, at their plane errors against the simulator's truth.
//!   cargo bench -p terrain_geometry --bench ground_plane

use nalgebra::Vector3;
use std::time::{Duration, Instant};
use terrain_geometry::stereo::{cloud_from_disparity, disparity, grey, SgbmParams};
use terrain_geometry::{GroundParams, GroundPlane};
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::{ground_from_base, SimConfig};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    // As the nodes run (ours and the peer alike: PCL allocates through the same malloc).
    terrain_core::allocator::keep_freed_buffers();
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let stereo = cfg.stereo();
    let mut frames = Vec::new();
    for t in [2.0, 7.0, 12.0, 17.0] {
        let g_from_base = ground_from_base(&scene, &cfg, t);
        let gl = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(false);
        let gr = g_from_base * cfg.base_from_camera() * cfg.camera_from_optical(true);
        let (l, r) = (render(&scene, &stereo.left, &gl, cfg.seed), render(&scene, &stereo.left, &gr, cfg.seed));
        let d = disparity(&grey(&l.rgb), &grey(&r.rgb), cfg.width, cfg.height, &SgbmParams::default()).unwrap();
        frames.push((cloud_from_disparity(&d, &stereo, 30.0), gl.rotation.inverse() * Vector3::z()));
    }
    let params = GroundParams::for_camera_pitch(cfg.camera_pitch_deg);
    let points: usize = frames.iter().map(|(c, _)| c.len()).sum::<usize>() / frames.len();
    println!(
        "ground plane on {} simulated 640x480 stereo clouds, {points} points each on average, one thread",
        frames.len()
    );
    let runs = 15;
    let mut report = Vec::new();
    for (name, fit) in [
        (
            "hough (ours)",
            &(|c: &_| GroundPlane::fit(c, &params, None))
                as &dyn Fn(&terrain_core::PointCloud) -> Result<GroundPlane, _>,
        ),
        ("pcl ransac 1000 it", &|c: &_| GroundPlane::fit_ransac(c, &params, 1000)),
    ] {
        let mut times = Vec::new();
        let mut worst: f64 = 0.0;
        for _ in 0..runs {
            for (cloud, truth) in &frames {
                let t0 = Instant::now();
                let g = fit(cloud).expect("ground in every frame");
                times.push(t0.elapsed());
                worst = worst.max(g.normal.dot(truth).clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        let m = median(times);
        println!("  {name:20} median {:7.2} ms per cloud, worst normal error {worst:.3} deg", m.as_secs_f64() * 1e3);
        report.push(m);
    }
    println!("  ratio: PCL RANSAC / ours = {:.2}x", report[1].as_secs_f64() / report[0].as_secs_f64());
}

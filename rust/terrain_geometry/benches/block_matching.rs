//! Block matching on 640×480 pairs: this crate's AVX2 matcher against OpenCV's StereoBM (the
//! matcher stereo_image_proc runs), taking turns in the same run on the same pairs and settings,
//! speckle filter included, one thread each. The two give the same disparities to the bit
//! (`tests/block_matching.rs`); this measures only the time.
//!   cargo bench -p terrain_geometry --bench block_matching

use std::path::PathBuf;
use std::time::{Duration, Instant};
use terrain_geometry::stereo::{grey, opencv_disparity_fixed_point, own_block_matching, SgbmParams};
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::{ground_from_base, SimConfig};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    terrain_core::allocator::keep_freed_buffers();
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let mut pairs = Vec::new();
    for name in ["cycles", "stairs"] {
        let load = |side: &str| {
            image::open(data.join(format!("stereodemo_oakd/{name}_{side}.png"))).unwrap().into_luma8().into_raw()
        };
        pairs.push((format!("OAK-D {name} (real)"), load("left"), load("right")));
    }
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    let g = ground_from_base(&scene, &cfg, 7.0) * cfg.base_from_camera();
    let (l, r) = (
        render(&scene, &cfg.stereo().left, &(g * cfg.camera_from_optical(false)), cfg.seed),
        render(&scene, &cfg.stereo().left, &(g * cfg.camera_from_optical(true)), cfg.seed),
    );
    pairs.push(("simulated off-road".into(), grey(&l.rgb), grey(&r.rgb)));
    let p = SgbmParams::default();
    println!(
        "block matching, 640x480, {} disparities, {} px window, speckle filter {} px, one thread; median of 25 rounds taken in turn",
        p.num_disparities, p.block_size, p.speckle_window_size
    );
    let rounds = 25;
    for (name, l, r) in &pairs {
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            let t = Instant::now();
            let a = own_block_matching(l, r, 640, 480, &p).unwrap().expect("this CPU has AVX2");
            ours.push(t.elapsed());
            let t = Instant::now();
            let b = opencv_disparity_fixed_point(l, r, 640, 480, &p).unwrap();
            theirs.push(t.elapsed());
            assert!(a == b, "{name}: the two disagree");
        }
        let (o, t) = (median(ours), median(theirs));
        println!(
            "  {name:<22} ours {:6.2} ms   OpenCV StereoBM {:6.2} ms   ours {:.2}x faster",
            ms(o),
            ms(t),
            ms(t) / ms(o)
        );
    }
}

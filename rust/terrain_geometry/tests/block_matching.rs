//! This crate's block matcher against OpenCV's StereoBM, pixel for pixel, on real pairs (the
//! OAK-D indoor pairs, MIT; PCL's outdoor road pair, BSD-3) and simulated off-road frames, over
//! the settings a user can give `terrain_stereo`.

use std::path::PathBuf;
use terrain_geometry::pcd::Pcd;
use terrain_geometry::stereo::{grey, opencv_disparity_fixed_point, own_block_matching, SgbmParams};
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::{ground_from_base, SimConfig};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data").join(rel)
}

/// Grey 640×480 pairs: name, left, right.
fn pairs() -> Vec<(String, Vec<u8>, Vec<u8>)> {
    let mut out = Vec::new();
    for name in ["cycles", "stairs"] {
        let load = |side: &str| {
            image::open(data(&format!("stereodemo_oakd/{name}_{side}.png"))).unwrap().into_luma8().into_raw()
        };
        out.push((format!("oakd {name}"), load("left"), load("right")));
    }
    let pcd = |side: &str| grey(&Pcd::load(&data(&format!("pcl_testdata/stereo_{side}.pcd"))).unwrap().rgb);
    out.push(("pcl road".into(), pcd("left"), pcd("right")));
    let cfg = SimConfig::default();
    assert_eq!((cfg.width, cfg.height), (640, 480));
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    for t in [3.0, 11.0] {
        let g = ground_from_base(&scene, &cfg, t) * cfg.base_from_camera();
        let (l, r) = (
            render(&scene, &cfg.stereo().left, &(g * cfg.camera_from_optical(false)), cfg.seed),
            render(&scene, &cfg.stereo().left, &(g * cfg.camera_from_optical(true)), cfg.seed),
        );
        out.push((format!("sim t={t}"), grey(&l.rgb), grey(&r.rgb)));
    }
    out
}

fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[test]
fn the_same_disparities_as_opencv_stereobm_to_the_bit() {
    if !avx2() {
        eprintln!("SKIPPED: no AVX2 on this CPU, so block matching runs on OpenCV's matcher itself");
        return;
    }
    let d = SgbmParams::default();
    let settings = [
        ("defaults", d.clone()),
        ("no speckle filter", SgbmParams { speckle_window_size: 0, ..d.clone() }),
        ("64 disparities, 15 % unique", SgbmParams { num_disparities: 64, uniqueness_ratio: 15, ..d.clone() }),
        ("no uniqueness test", SgbmParams { uniqueness_ratio: 0, ..d.clone() }),
        ("5 px window", SgbmParams { block_size: 5, ..d.clone() }),
        ("21 px window, 128 disparities", SgbmParams { block_size: 21, num_disparities: 128, ..d.clone() }),
        ("min disparity 4", SgbmParams { min_disparity: 4, ..d.clone() }),
        ("min disparity -8", SgbmParams { min_disparity: -8, num_disparities: 48, ..d.clone() }),
        ("three threads", SgbmParams { threads: 3, ..d.clone() }),
    ];
    let (pairs, mut total) = (pairs(), 0);
    for (name, l, r) in &pairs {
        for (what, p) in &settings {
            let ours = own_block_matching(l, r, 640, 480, p).unwrap().expect("AVX2 and 16-bit sums: ours runs");
            let theirs = opencv_disparity_fixed_point(l, r, 640, 480, p).unwrap();
            let unmatched = (p.min_disparity - 1) * 16;
            let matched = theirs.iter().filter(|&&v| v as i32 != unmatched).count();
            // Real matches, not two images of "none" (a 5 px window on the indoor stairs keeps
            // the fewest, 7 401).
            assert!(matched > 5_000, "{name}, {what}: only {matched} matched pixels");
            total += matched;
            let differ = ours.iter().zip(&theirs).filter(|(a, b)| a != b).count();
            let first = ours.iter().zip(&theirs).position(|(a, b)| a != b);
            assert_eq!(differ, 0, "{name}, {what}: {differ} pixels differ, the first at {first:?}");
        }
    }
    // Over all pairs and settings, most pixels are matched.
    assert!(total > pairs.len() * settings.len() * 640 * 480 * 2 / 5, "{total} matched in all");
}

#[test]
fn settings_beyond_16_bit_sums_are_left_to_opencv() {
    let (_, l, r) = pairs().swap_remove(0);
    let wide = SgbmParams { block_size: 23, ..SgbmParams::default() };
    assert!(own_block_matching(&l, &r, 640, 480, &wide).unwrap().is_none());
    // …and `disparity` still answers, through OpenCV.
    let d = terrain_geometry::stereo::disparity(&l, &r, 640, 480, &wide).unwrap();
    assert!(d.iter().filter(|v| v.is_finite()).count() > 640 * 480 / 5);
}

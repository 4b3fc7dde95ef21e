//! Real third-party clouds (PCL's test data, BSD-3; `data/pcl_testdata/`).

use std::path::PathBuf;
use terrain_geometry::ground::{heights, label, HeightLabel};
use terrain_geometry::pcd::Pcd;
use terrain_geometry::{GroundParams, GroundPlane};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/pcl_testdata").join(rel)
}

const FLOOR_FRAMES: [&str; 3] =
    ["frame_20121214T142255.814212.pcd", "frame_20121214T142256.068683.pcd", "frame_20121214T142256.332395.pcd"];

/// The RGB-D camera looks down at the floor at roughly 45°.
fn floor_params() -> GroundParams {
    GroundParams { max_tilt_deg: 25.0, ..GroundParams::for_camera_pitch(45.0) }
}

/// Fraction of the points whose pixel lies in `[u0, u1) x [v0, v1)` that get `want`.
fn fraction(
    cloud: &terrain_core::PointCloud,
    h: &[f32],
    rect: (u32, u32, u32, u32),
    want: HeightLabel,
) -> (f64, usize) {
    let (u0, u1, v0, v1) = rect;
    let px = cloud.pixel.as_ref().unwrap();
    let inside: Vec<usize> =
        (0..px.len()).filter(|&i| (u0..u1).contains(&px[i].0) && (v0..v1).contains(&px[i].1)).collect();
    let hits = inside.iter().filter(|&&i| label(h[i], 0.04) == want).count();
    (hits as f64 / inside.len().max(1) as f64, inside.len())
}

#[test]
fn floor_frames_plane_agrees_with_pcl_ransac_and_objects_are_obstacles() {
    let mut prior = None;
    for f in FLOOR_FRAMES {
        let cloud = Pcd::load(&data(&format!("grabber_sequences/{f}"))).unwrap().cloud();
        let hough = GroundPlane::fit(&cloud, &floor_params(), prior.as_ref()).unwrap();
        let ransac = GroundPlane::fit_ransac(&cloud, &floor_params(), 1000).unwrap();
        let angle = hough.angle_deg(&ransac);
        eprintln!(
            "{f}: hough {:?} h {:.3}, ransac h {:.3}, angle {angle:.3} deg",
            hough.normal.as_slice(),
            hough.height_m,
            ransac.height_m
        );
        assert!(angle < 1.0, "{f}: Hough and PCL RANSAC planes differ by {angle:.2} deg");
        assert!((hough.height_m - ransac.height_m).abs() < 0.02, "{f}");
        let h = heights(&cloud, &hough);
        // Hand-marked from the colour image: the laptop's lid, the box, open carpet in front.
        let (laptop, n1) = fraction(&cloud, &h, (160, 350, 165, 270), HeightLabel::Obstacle);
        let (boxed, n2) = fraction(&cloud, &h, (400, 480, 215, 280), HeightLabel::Obstacle);
        let (floor, n3) = fraction(&cloud, &h, (40, 600, 360, 470), HeightLabel::Traversable);
        eprintln!("  laptop {laptop:.3} of {n1}, box {boxed:.3} of {n2}, floor {floor:.3} of {n3}");
        assert!(n1 > 5000 && laptop > 0.95, "{f}: laptop {laptop} of {n1} points labelled obstacle");
        assert!(n2 > 3000 && boxed > 0.95, "{f}: box {boxed} of {n2} points labelled obstacle");
        assert!(n3 > 20000 && floor > 0.98, "{f}: floor {floor} of {n3} points traversable");
        prior = Some(hough);
    }
}

#[test]
fn mug_stands_on_the_table() {
    let pcd = Pcd::load(&data("table_scene_mug_stereo_textured.pcd")).unwrap();
    let cloud = pcd.cloud();
    // A table-top scene under a metre across: centimetre voxels and band. The wall behind is a
    // bigger plane, but outside the orientation cap, as it should be. Most of the wall lies
    // below the table's plane: the table is the support surface here (a table-top robot's
    // ground), not the lowest one, so the lowest-surface rule is off.
    let params = GroundParams {
        max_below_ratio: f64::INFINITY,
        max_tilt_deg: 40.0,
        voxel_m: 0.01,
        inlier_band_m: 0.01,
        height_step_m: 0.005,
        ..GroundParams::for_camera_pitch(50.0)
    };
    let table = GroundPlane::fit(&cloud, &params, None).unwrap();
    let ransac = GroundPlane::fit_ransac(&cloud, &params, 2000).unwrap();
    assert!(table.angle_deg(&ransac) < 1.0, "Hough vs RANSAC: {:.2} deg", table.angle_deg(&ransac));
    let h = heights(&cloud, &table);
    // Hand-marked from the colour image: open table below the mug, and the mug's body.
    let (open_table, n1) = fraction(&cloud, &h, (150, 620, 390, 470), HeightLabel::Traversable);
    let (mug, n2) = fraction(&cloud, &h, (345, 430, 245, 330), HeightLabel::Obstacle);
    let px = cloud.pixel.as_ref().unwrap();
    let mug_top = (0..h.len())
        .filter(|&i| (345..430).contains(&px[i].0) && (245..330).contains(&px[i].1))
        .map(|i| h[i])
        .fold(f32::MIN, f32::max);
    eprintln!("table {:?} at {:.3} m; open table {open_table:.3} of {n1} traversable; mug {mug:.3} of {n2} obstacle, top {mug_top:.3} m", table.normal.as_slice(), table.height_m);
    assert!(n1 > 10000 && open_table > 0.97, "open table: {open_table} of {n1}");
    assert!(n2 > 2000 && mug > 0.8, "mug: {mug} of {n2}");
    assert!((0.07..0.15).contains(&mug_top), "mug top {mug_top} m above the table");
}

//! Real stereo pairs through the ROS-free stereo path (OpenCV matching → points → Hough plane):
//! the OAK-D indoor pairs (MIT, `data/stereodemo_oakd/`) and PCL's outdoor road pair (BSD-3).

use std::path::PathBuf;
use terrain_core::{PinholeCamera, PointCloud, StereoCamera};
use terrain_geometry::ground::heights;
use terrain_geometry::pcd::Pcd;
use terrain_geometry::stereo::{cloud_from_disparity, disparity, grey, SgbmParams};
use terrain_geometry::{GroundParams, GroundPlane};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data").join(rel)
}

fn oakd() -> StereoCamera {
    StereoCamera {
        left: PinholeCamera { width: 640, height: 480, fx: 451.0345, fy: 451.0345, cx: 299.0384, cy: 255.1650 },
        baseline_m: 0.075,
    }
}

fn oakd_pair(name: &str, params: &SgbmParams) -> PointCloud {
    let load =
        |side: &str| image::open(data(&format!("stereodemo_oakd/{name}_{side}.png"))).unwrap().into_luma8().into_raw();
    let d = disparity(&load("left"), &load("right"), 640, 480, params).unwrap();
    cloud_from_disparity(&d, &oakd(), 6.0)
}

/// Heights of the points whose pixel lies in `[u0, u1) x [v0, v1)`.
fn region(cloud: &PointCloud, h: &[f32], (u0, u1, v0, v1): (u32, u32, u32, u32)) -> Vec<f32> {
    let px = cloud.pixel.as_ref().unwrap();
    (0..h.len()).filter(|&i| (u0..u1).contains(&px[i].0) && (v0..v1).contains(&px[i].1)).map(|i| h[i]).collect()
}

fn share(hs: &[f32], f: impl Fn(f32) -> bool) -> f64 {
    hs.iter().filter(|&&h| f(h)).count() as f64 / hs.len().max(1) as f64
}

#[test]
fn oakd_cycles_floor_found_and_bike_above_threshold() {
    let cloud = oakd_pair("cycles", &SgbmParams { num_disparities: 64, ..SgbmParams::default() });
    let floor =
        GroundPlane::fit(&cloud, &GroundParams { max_tilt_deg: 25.0, ..GroundParams::for_camera_pitch(30.0) }, None)
            .unwrap();
    let h = heights(&cloud, &floor);
    // Hand-marked on the left image: open parquet in front, and the kids' bike.
    let parquet = region(&cloud, &h, (280, 430, 360, 470));
    let bike = region(&cloud, &h, (170, 360, 185, 300));
    // Traversable as the labels have it: not more than 4 cm above the plane.
    let (flat, raised) = (share(&parquet, |h| h <= 0.04), share(&bike, |h| h > 0.04));
    let bike_top = bike.iter().cloned().fold(f32::MIN, f32::max);
    eprintln!("floor {:?} camera {:.2} m up; parquet {flat:.3} of {} traversable; bike {raised:.3} of {} above 4 cm, top {bike_top:.2} m", floor.normal.as_slice(), floor.height_m, parquet.len(), bike.len());
    assert!((0.8..1.3).contains(&floor.height_m), "camera height {}", floor.height_m);
    assert!(parquet.len() > 5000 && flat > 0.95, "parquet: {flat} of {}", parquet.len());
    assert!(bike.len() > 2000 && raised > 0.6, "bike: {raised} of {}", bike.len());
    assert!((0.3..0.8).contains(&bike_top), "bike top {bike_top} m");
}

#[test]
fn oakd_stairs_flight_is_the_support_surface() {
    // No level floor in view: looking down a flight of stairs. Semi-global matching sees the
    // treads; the plane through their nosings is what the robot would stand on, tilted well
    // away from level, and the banisters stand above it.
    let cloud = oakd_pair(
        "stairs",
        &SgbmParams { num_disparities: 64, block_matching: false, block_size: 5, ..SgbmParams::default() },
    );
    // The treads and risers lie under the plane through the nosings: a flight is not the
    // lowest surface in view, so that rule is off here.
    let params = GroundParams {
        max_tilt_deg: 25.0,
        min_inlier_fraction: 0.03,
        max_below_ratio: f64::INFINITY,
        ..GroundParams::for_camera_pitch(40.0)
    };
    let flight = GroundPlane::fit(&cloud, &params, None).unwrap();
    let level = GroundParams::for_camera_pitch(40.0).expected_normal;
    let tilt = flight.normal.dot(&level).clamp(-1.0, 1.0).acos().to_degrees();
    let h = heights(&cloud, &flight);
    let banister = region(&cloud, &h, (130, 200, 20, 200));
    eprintln!(
        "flight {:?} at {:.2} m, {tilt:.1} deg from level, banister {:.3} of {} above 4 cm",
        flight.normal.as_slice(),
        flight.height_m,
        share(&banister, |h| h > 0.04),
        banister.len()
    );
    assert!(tilt > 10.0, "the stairs' plane is only {tilt:.1} deg from level");
    assert!(banister.len() > 500 && share(&banister, |h| h > 0.04) > 0.9);
}

#[test]
fn outdoor_road_pair_ground_and_trees() {
    let road = StereoCamera {
        left: PinholeCamera { width: 640, height: 480, fx: 368.5347, fy: 368.5347, cx: 318.1122, cy: 224.3349 },
        baseline_m: 0.8387445,
    };
    let (l, r) = (
        Pcd::load(&data("pcl_testdata/stereo_left.pcd")).unwrap(),
        Pcd::load(&data("pcl_testdata/stereo_right.pcd")).unwrap(),
    );
    // The asphalt is weakly textured: semi-global matching fills it where block matching cannot.
    let d = disparity(
        &grey(&l.rgb),
        &grey(&r.rgb),
        640,
        480,
        &SgbmParams { num_disparities: 128, block_matching: false, block_size: 5, ..SgbmParams::default() },
    )
    .unwrap();
    let cloud = cloud_from_disparity(&d, &road, 40.0);
    // A car-mounted camera looking ahead; metre-scale scene, so 10 cm voxels and band.
    let params = GroundParams {
        max_tilt_deg: 20.0,
        voxel_m: 0.1,
        inlier_band_m: 0.1,
        height_step_m: 0.05,
        ..GroundParams::for_camera_pitch(0.0)
    };
    let ground = GroundPlane::fit(&cloud, &params, None).unwrap();
    let h = heights(&cloud, &ground);
    let asphalt = region(&cloud, &h, (160, 560, 250, 320));
    let tree = region(&cloud, &h, (220, 460, 15, 145));
    eprintln!(
        "road {:?} camera {:.2} m up; asphalt {:.3} of {} within 15 cm; tree {:.3} of {} above 15 cm",
        ground.normal.as_slice(),
        ground.height_m,
        share(&asphalt, |h| h.abs() < 0.15),
        asphalt.len(),
        share(&tree, |h| h > 0.15),
        tree.len()
    );
    assert!((1.0..2.2).contains(&ground.height_m), "camera height {}", ground.height_m);
    assert!(asphalt.len() > 2000 && share(&asphalt, |h| h.abs() < 0.15) > 0.8);
    assert!(tree.len() > 5000 && share(&tree, |h| h > 0.15) > 0.95);
}

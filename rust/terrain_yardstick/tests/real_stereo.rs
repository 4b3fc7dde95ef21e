//! The geometry yardstick on real stereo (`stereo_scenes`): with only the calibration and a
//! nominal mount to go on, the default stack finds the road's plane within 1.5° and 5 % of the
//! camera height, labels ≥ 95 % of road points traversable and ≥ 95 % of the points more than
//! 20 cm up obstacle, and gives depth to ≥ 50 % of the road in range — where the block matching
//! it shipped with gave a few percent on the real pairs. On the ORFD track (real image and
//! LiDAR, the right view made from them) its depth is held to the LiDAR's.

use terrain_yardstick::stereo_scenes::{load, repo_data, score, Method};

#[test]
fn the_default_stack_holds_on_real_pairs() {
    let scenes = load(&repo_data()).unwrap();
    assert_eq!(scenes.iter().map(|s| s.name).collect::<Vec<_>>(), ["pcl_road", "oakd_hallway", "orfd_track"]);
    let (default, bm) = (Method::default_stack(), Method::all()[2].clone());
    assert!(bm.name.starts_with("bm full-size"), "{}", bm.name);
    let mut problems = Vec::new();
    for scene in &scenes {
        let truth = scene.truth_plane().unwrap();
        let s = score(scene, &default, &truth).unwrap();
        eprintln!(
            "{}: {:?}, {:.2} deg, {:.1} %; road {:.3} of {}; raised {:.3} of {}; coverage {:.3}; sigma {:?}",
            s.scene,
            s.plane.as_ref().map(|g| g.height_m),
            s.angle_err_deg,
            100.0 * s.height_err,
            s.road_traversable,
            s.road_points,
            s.raised_obstacle,
            s.raised_points,
            s.road_coverage,
            s.sigma_px
        );
        let mut check = |ok: bool, what: String| {
            if !ok {
                problems.push(format!("{}: {what}", s.scene));
            }
        };
        check(s.plane.is_ok(), format!("no plane: {:?}", s.plane.as_ref().err()));
        check(s.angle_err_deg <= 1.5, format!("plane {:.2} deg off", s.angle_err_deg));
        check(s.height_err <= 0.05, format!("camera height {:.1} % off", 100.0 * s.height_err));
        check(
            s.road_traversable >= 0.95 && s.road_points > 5000,
            format!("road {:.3} of {}", s.road_traversable, s.road_points),
        );
        check(s.road_coverage >= 0.5, format!("road coverage {:.3}", s.road_coverage));
        match s.road_depth_err {
            // The LiDAR scene: within 15 m it holds the track and its verges, hardly anything
            // raised; its depth is measured.
            Some((median, gross)) => check(
                median <= 0.03 && gross <= 0.05,
                format!("road depth off by {median:.3} (median), {gross:.3} over 5 %"),
            ),
            None => {
                check(
                    s.raised_obstacle >= 0.95 && s.raised_points > 1000,
                    format!("raised {:.3} of {}", s.raised_obstacle, s.raised_points),
                );
                // Against block matching on the same real pair: the road's coverage is what
                // semi-global matching is the default for. (Not on the made right view, which
                // is kinder to block matching than a real camera.)
                let b = score(scene, &bm, &truth).unwrap();
                check(
                    s.road_coverage > b.road_coverage + 0.2,
                    format!("coverage {:.3} vs bm's {:.3}", s.road_coverage, b.road_coverage),
                );
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn a_wrong_mount_is_not_believed_on_a_real_pair() {
    // The road pair with a mount that puts the camera 2.2 m up (it is 1.5): the fit is found
    // but not believed, and the score says so instead of scoring a plane.
    let mut scenes = load(&repo_data()).unwrap();
    let mut road = scenes.remove(0);
    assert_eq!(road.name, "pcl_road");
    let truth = road.truth_plane().unwrap();
    road.mount.2 = 2.2;
    let s = score(&road, &Method::default_stack(), &truth).unwrap();
    let why = s.plane.unwrap_err();
    assert!(why.contains("where the mount says 2.20 m"), "{why}");
}

#[test]
fn the_same_real_frame_gives_the_same_plane_and_more_range_keeps_the_ground() {
    use terrain_geometry::{GroundParams, GroundTracker, StereoNoise, TrackerParams};
    let mut scenes = load(&repo_data()).unwrap();
    let mut road = scenes.remove(0);
    let m = Method::default_stack();
    let noise = Some(StereoNoise { fb_px_m: road.camera.left.fx * road.camera.baseline_m, disparity_sigma_px: 0.5 });
    let cloud = road.cloud(&m.matching).unwrap();
    let mut tracker = GroundTracker::new(GroundParams::for_camera_pitch(20.0), TrackerParams::default());
    let first = tracker.update(&cloud, &road.nominal_mount(), noise).unwrap();
    assert!(first.problem().is_none(), "{:?}", first.problem());
    for k in 1..20 {
        let e = tracker.update(&cloud, &road.nominal_mount(), noise).unwrap();
        assert_eq!((e.plane.normal, e.plane.height_m), (first.plane.normal, first.plane.height_m), "frame {k}");
    }
    // 40 m of range instead of 15 adds far points (trees, buildings, the far lot): the ground is
    // still found, as close to the truth.
    let truth = road.truth_plane().unwrap();
    road.max_range_m = 40.0;
    let s = score(&road, &m, &truth).unwrap();
    assert!(
        s.plane.is_ok() && s.angle_err_deg <= 1.5 && s.height_err <= 0.05,
        "{:?} {:.2} deg",
        s.plane,
        s.angle_err_deg
    );
}

//! The shipped bag through the real graph — Debian's stereo_image_proc and terrain_nav's
//! stereo_ground on a real roscore, played by rosbag — against the simulator's truth. One
//! replay, two verdicts, so CI pays for the replay once.

use terrain_replay::truth_eval::{depth_error, ground_error};
use terrain_replay::{replay, ReplayOptions};
use terrain_sim::scene::Class;
use terrain_tests::Sample;

#[test]
fn sample_bag_replay_matches_truth() {
    let Sample { bag, truth, work } = Sample::open("replay");
    let topics = ["/stereo/points2", "/stereo_ground/labelled_cloud", "/stereo_ground/ground_plane"];
    // 0.3x: recording every full cloud (~20 MB a frame with the labelled one) beside the whole
    // graph saturates 2 cores at 10 Hz, and at 0.5x a CI run still lost 35 of 201 clouds. This
    // test is about accuracy; throughput is `replay_bench`'s (which records only small topics).
    let opts = ReplayOptions { rate: 0.3, ..ReplayOptions::new(&bag, &work, &topics) };
    let recorded = replay(&opts, |step| eprintln!("[replay] {step}")).unwrap();

    // stereo_image_proc's points2 against the truth depth on textured ground within 8 m.
    let ground = [Class::Gravel as u8, Class::ShortGrass as u8, Class::Mud as u8];
    let r = depth_error(&recorded, "/stereo/points2", &truth, &ground, 8.0).unwrap();
    eprintln!("[replay] depth: {r:?}");
    assert!(
        r.matched_frames as f64 >= 0.95 * truth.frames() as f64,
        "{} of {} frames",
        r.matched_frames,
        truth.frames()
    );
    assert!(r.median_rel_error < 0.02, "median relative depth error {:.4}", r.median_rel_error);
    assert!(r.coverage > 0.6, "only {:.2} of textured ground within 8 m got a depth", r.coverage);
    assert!(r.gross_fraction < 0.05, "{:.3} of depths off by more than 10 %", r.gross_fraction);

    // stereo_ground's plane and labels: obstacles over 15 cm (truth surface above 19 cm, to
    // leave the threshold's own noise out) within 8 m, and bare ground.
    let g = ground_error(&recorded, "/stereo_ground/ground_plane", "/stereo_ground/labelled_cloud", &truth, 0.19, 8.0)
        .unwrap();
    eprintln!("[replay] ground: {g:?}");
    assert!(g.frames as f64 >= 0.95 * truth.frames() as f64, "{} planes for {} frames", g.frames, truth.frames());
    assert!(g.max_normal_error_deg < 0.5, "plane normal off by up to {:.3} deg", g.max_normal_error_deg);
    assert!(g.max_height_error_m < 0.02, "camera height off by up to {:.3} m", g.max_height_error_m);
    assert!(
        g.obstacle_points > 100_000 && g.obstacle_recall > 0.95,
        "obstacle recall {:.3} of {}",
        g.obstacle_recall,
        g.obstacle_points
    );
    assert!(
        g.ground_points > 1_000_000 && g.ground_traversable > 0.97,
        "ground traversable {:.3} of {}",
        g.ground_traversable,
        g.ground_points
    );
    std::fs::remove_dir_all(&work).ok();
}

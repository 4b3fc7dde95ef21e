//! The paper's §5.2.2 through the real graph: taught "path drivable, grass beside it costly",
//! the planner keeps to a gravel path that stereo cannot tell from the grass around it. The
//! same planner on the same replay's stereo-only maps is the baseline.

use terrain_map::inflate::InflationParams;
use terrain_replay::map_eval::{path_error, Navigation};
use terrain_replay::{replay, sample, ReplayOptions};
use terrain_tests::Sample;

#[test]
fn taught_planner_keeps_to_the_path() {
    let s = Sample::open("path_following");
    let model_path =
        s.save(&sample::teach_path_model(&s.bag, &s.truth, sample::TEACH_FRAME).unwrap(), "path_model.json");
    let Sample { bag, truth, work } = s;
    let goal = sample::sample_goal();
    let topics = ["/terrain_costmap/costmap", "/terrain_costmap/stereo_only", "/terrain_planner/path"];
    // Half speed, as navigation_replay: the paths' course is judged here, not their count.
    let opts = ReplayOptions {
        rate: 0.5,
        push_model: Some(&model_path),
        goal: Some(goal),
        ..ReplayOptions::new(&bag, &work, &topics)
    };
    let recorded = replay(&opts, |s| eprintln!("[path] {s}")).unwrap();
    let nav = Navigation::read(&recorded, topics[0], topics[1], topics[2]).unwrap();
    let p = path_error(&nav, &truth.map().unwrap(), goal, &InflationParams::default(), 0.15);
    eprintln!("[path] {p:#?}");
    // Measured 2026-12-13: 0.846 of the taught paths on gravel (mud on the path makes it step
    // onto grass), 0.643 of those planned on the stereo-only maps.
    assert!(p.planned > 50, "only {} paths", p.planned);
    assert!(p.gravel_fraction > 0.78, "taught: only {:.3} of the path on gravel", p.gravel_fraction);
    assert!(
        p.gravel_fraction > p.stereo_only_gravel_fraction + 0.1,
        "taught {:.3} vs stereo alone {:.3} on gravel",
        p.gravel_fraction,
        p.stereo_only_gravel_fraction
    );
    assert_eq!(p.points_on_tall_obstacles, 0);
    std::fs::remove_dir_all(&work).ok();
}

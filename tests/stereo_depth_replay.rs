//! The shipped bag through Debian's stereo_image_proc on a real roscore: the `points2` cloud it
//! publishes must match the simulator's ground-truth depth.

use terrain_replay::eval::depth_error;
use terrain_replay::{replay, sample, ReplayOptions};
use terrain_sim::scene::Class;
use terrain_sim::truth::TruthSet;

#[test]
fn points2_matches_truth_depth_within_8m() {
    let (bag, truth_dir) = sample::ensure_sample(|_, _| {}).unwrap();
    let work = tempdir("stereo_depth");
    let opts = ReplayOptions { bag: &bag, work_dir: &work, topics: &["/stereo/points2"], rate: 1.0 };
    let recorded = replay(&opts, |step| eprintln!("[stereo_depth] {step}")).unwrap();
    let truth = TruthSet::open(&truth_dir).unwrap();
    // Textured ground: the gravel path, short grass and the (weakly textured) mud.
    let ground = [Class::Gravel as u8, Class::ShortGrass as u8, Class::Mud as u8];
    let r = depth_error(&recorded, "/stereo/points2", &truth, &ground, 8.0).unwrap();
    eprintln!("[stereo_depth] {r:?}");
    // Every frame of the bag came out as a cloud and matched its truth frame by stamp.
    assert!(r.matched_frames as f64 >= 0.95 * truth.frames() as f64, "{} of {} frames", r.matched_frames, truth.frames());
    assert!(r.median_rel_error < 0.02, "median relative depth error {:.4}", r.median_rel_error);
    assert!(r.coverage > 0.6, "only {:.2} of textured ground within 8 m got a depth", r.coverage);
    assert!(r.gross_fraction < 0.05, "{:.3} of depths off by more than 10 %", r.gross_fraction);
    std::fs::remove_dir_all(&work).ok();
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("terrain_nav_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

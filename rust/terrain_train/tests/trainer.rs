//! The §3.1 trainer on a small real dataset (crops of PCL's RGB-D floor frames, two classes):
//! loss falls and accuracy rises well above chance, a corrupt image is skipped with a warning,
//! an interrupted run resumed from its checkpoint ends with exactly the uninterrupted run's
//! weights, and the export loads as the classifier's `paper` backbone.

mod common;

use terrain_features::backbone::Backbone;
use terrain_features::paper_features::PaperFeatures;
use terrain_features::weights;
use terrain_train::backend::{train_on, TrainDevice};
use terrain_train::dataset::ImageFolder;
use terrain_train::train::{TrainOptions, EXPORTED};

#[test]
fn loss_falls_accuracy_rises_and_corrupt_images_are_skipped() {
    let root = common::temp("learns");
    common::make_folder(&root.join("train"), Some(&root.join("val")), &common::FRAMES, 40);
    std::fs::write(root.join("train/carpet/broken.jpg"), b"\xff\xd8\xff\xe0 not really a jpeg").unwrap();
    let tr = ImageFolder::open(&root.join("train")).unwrap();
    let va = ImageFolder::open_like(&root.join("val"), &tr).unwrap();
    assert_eq!(tr.classes, ["carpet", "obstacle"]);
    // Three iterations (of 4 subsets each): the run is seeded, and its loss falls to 0.77 of the
    // first iteration's (measured); a fourth cost CI ~45 s for 0.58.
    let opt = TrainOptions { iterations: 3, batch: 16, seed: 3, mean_images: 10_000 };
    let mut log = Vec::new();
    let progress =
        train_on(TrainDevice::Cpu, &tr, Some(&va), &root.join("out"), &opt, &mut |_, _, _, _| {}, &mut |s| {
            log.push(s.clone())
        })
        .unwrap();
    for s in &log {
        eprintln!("{s:?}");
    }
    let (first, last) = (&log[0], &log[log.len() - 1]);
    // The corrupt file: skipped in each of the 4 subsets of every iteration, the rest trained on.
    assert!(log.iter().all(|s| s.skipped == 4 && s.images == 4 * (tr.items.len() - 1)), "{log:?}");
    assert!(last.loss < 0.8 * first.loss, "loss {} -> {}", first.loss, last.loss);
    let val = last.val_top1.unwrap();
    assert!(val > 0.8, "validation top-1 {val} (chance 0.5)");
    assert!(last.train_top1 > 0.8);
    assert_eq!(progress.done, 3);
    // The export is a `paper` backbone the classifier loads, with the mean it was trained on.
    let bb = PaperFeatures::load(&root.join("out").join(EXPORTED)).unwrap();
    let g = bb.features(&vec![128u8; 119 * 119 * 3], 119, 119);
    assert_eq!((g.rows, g.cols, g.dim), (5, 5, 96));
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn a_resumed_run_ends_with_the_uninterrupted_runs_weights() {
    // One worker thread of its own: burn's CPU reductions split work by rayon's stealing,
    // which another test running beside this one would change in the last bits. (The
    // initialisation is keyed by the seed alone: the other test's reseeding does not reach it.)
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(resumed_equals_uninterrupted);
}

fn resumed_equals_uninterrupted() {
    let root = common::temp("resume");
    common::make_folder(&root.join("train"), None, &common::FRAMES[..1], 4);
    let tr = ImageFolder::open(&root.join("train")).unwrap();
    let two = TrainOptions { iterations: 2, batch: 8, seed: 5, mean_images: 10_000 };
    train_on(TrainDevice::Cpu, &tr, None, &root.join("whole"), &two, &mut |_, _, _, _| {}, &mut |_| {}).unwrap();
    // Interrupted after one iteration, then run again to two: it resumes from the checkpoint.
    let one = TrainOptions { iterations: 1, ..two.clone() };
    train_on(TrainDevice::Cpu, &tr, None, &root.join("split"), &one, &mut |_, _, _, _| {}, &mut |_| {}).unwrap();
    let mut resumed_from = None;
    let p = train_on(
        TrainDevice::Cpu,
        &tr,
        None,
        &root.join("split"),
        &two,
        &mut |it, _, _, _| {
            resumed_from.get_or_insert(it);
        },
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(resumed_from, Some(1), "the second run starts at iteration 1");
    assert_eq!(p.history.len(), 2);
    let a = weights::load(&root.join("whole").join(EXPORTED)).unwrap();
    let b = weights::load(&root.join("split").join(EXPORTED)).unwrap();
    for (name, t) in &a.tensors {
        assert!(t.data == b.tensors[name].data, "{name} differs after resuming");
    }
    // Resuming with another seed would not be the same run: refused, naming why.
    let other = TrainOptions { seed: 6, ..two };
    let err = train_on(TrainDevice::Cpu, &tr, None, &root.join("split"), &other, &mut |_, _, _, _| {}, &mut |_| {})
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("seed 5") && err.contains("seed 6"), "{err}");
    std::fs::remove_dir_all(&root).ok();
}

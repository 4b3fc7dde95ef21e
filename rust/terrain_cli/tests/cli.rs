//! `terrain_nav train`, `classify` and `eval` as a user runs them, on the real floor frames.

use std::path::{Path, PathBuf};
use std::process::Command;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor").join(rel)
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_terrain_nav")).args(args).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn train_classify_eval_and_learning_curve() {
    let dir = std::env::temp_dir().join(format!("terrain_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (f1, f2) = ("frame_20121214T142255.814212", "frame_20121214T142256.068683");
    let model = dir.join("floor.json");
    let (ok, out) = run(&["train", "--image", s(&data(&format!("{f1}.png"))), "--strokes", s(&data(&format!("{f1}_strokes.png"))), "--out", s(&model)]);
    assert!(ok, "{out}");
    assert!(out.contains("trained on 6420 labelled pixels"), "{out}");

    let (ok, out) = run(&["classify", "--device", "cpu", "--model", s(&model), "--image", s(&data(&format!("{f2}.png"))), "--out-dir", s(&dir)]);
    assert!(ok && out.contains("labelling on the CPU"), "{out}");
    let labels = image::open(dir.join(format!("{f2}_labels.png"))).unwrap().to_luma8();
    let overlay = image::open(dir.join(format!("{f2}_overlay.png"))).unwrap().to_rgb8();
    assert_eq!((labels.dimensions(), overlay.dimensions()), ((640, 480), (640, 480)));
    // The bottom of the frame is carpet (drivable, 1), the top hard floor (obstacle, 2).
    assert_eq!(labels.get_pixel(320, 460).0[0], 1);
    assert_eq!(labels.get_pixel(100, 60).0[0], 2);
    // The GPU path (Mesa's lavapipe in CI) writes the same labels.
    let gpu_dir = dir.join("gpu");
    let (ok, out) = run(&["classify", "--device", "gpu", "--model", s(&model), "--image", s(&data(&format!("{f2}.png"))), "--out-dir", s(&gpu_dir)]);
    assert!(ok && out.contains("labelling on the GPU"), "{out}");
    assert_eq!(image::open(gpu_dir.join(format!("{f2}_labels.png"))).unwrap().to_luma8(), labels, "GPU labels differ from the CPU's");
    let (ok, out) = run(&["classify", "--device", "cuda", "--model", s(&model), "--image", s(&data(&format!("{f2}.png"))), "--out-dir", s(&gpu_dir)]);
    assert!(!ok && out.contains("expected cpu, gpu or auto"), "{out}");

    let curve = dir.join("curve");
    let (ok, out) = run(&[
        "eval", "--model", s(&model), "--image", s(&data(&format!("{f2}.png"))), "--truth", s(&data(&format!("{f2}_truth.png"))),
        "--curve", s(&curve), "--train-image", s(&data(&format!("{f1}.png"))), "--train-strokes", s(&data(&format!("{f1}_strokes.png"))),
    ]);
    assert!(ok, "{out}");
    let acc: f64 = out.split("accuracy ").nth(1).and_then(|r| r.split(';').next()).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("{out}"));
    assert!(acc > 0.94, "{out}");
    let csv = std::fs::read_to_string(curve.with_extension("csv")).unwrap();
    assert!(csv.starts_with("labelled_pixels,mean_iou,accuracy\n") && csv.lines().count() >= 7, "{csv}");
    assert_eq!(image::open(curve.with_extension("png")).unwrap().to_rgb8().dimensions(), (640, 400));

    // Bad input is a clear error, not a crash.
    let (ok, out) = run(&["classify", "--model", s(&data(&format!("{f2}.png"))), "--image", s(&data(&format!("{f2}.png"))), "--out-dir", s(&dir)]);
    assert!(!ok && out.contains("not a terrain_nav model file"), "{out}");
    let (ok, out) = run(&["train", "--backbone", "paper", "--image", s(&data(&format!("{f1}.png"))), "--strokes", s(&data(&format!("{f1}_strokes.png"))), "--out", s(&model)]);
    assert!(!ok && out.contains("has no trained weights yet"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}

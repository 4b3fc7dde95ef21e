//! `terrain_nav train`, `classify` and `eval` as a user runs them, on the real floor frames;
//! `terrain_nav run --bag` on the sample bag: the sample bag through the whole graph in one
//! process, without a roscore, every stereo frame labelled and mapped, a path out, and two runs
//! giving the same cost map to the byte.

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
    let (ok, out) = run(&[
        "train",
        "--image",
        s(&data(&format!("{f1}.png"))),
        "--strokes",
        s(&data(&format!("{f1}_strokes.png"))),
        "--out",
        s(&model),
    ]);
    assert!(ok, "{out}");
    assert!(out.contains("trained (regions recipe) on") && out.contains("of 1 image(s)"), "{out}");
    // Its stderr is no terminal here, as in a log: the progress comes as plain lines.
    assert!(
        out.contains("features of the stroked images: 1/1 [")
            && out.contains("features of the stroked images: done in"),
        "{out}"
    );
    // The self-check before a push: each of the eight strokes left out in turn.
    assert!(
        out.contains("self-check: expected accuracy 0.") && out.contains("self-check: strokes left out: 8/8 ["),
        "{out}"
    );
    assert!(out.contains("untaught above novelty ") && out.contains("coverage: drivable "), "{out}");
    assert!(
        out.contains("unpainted: ") && out.contains(" % of the painted image(s) is of a kind no stroke touched"),
        "{out}"
    );

    // Where to paint next, on the stroked frame (its strokes given, so kinds of ground they
    // never touched are asked about too) and another: ranked regions, none on what the strokes
    // covered, each frame written with its regions boxed.
    let (ok, out) = run(&[
        "suggest",
        "--device",
        "cpu",
        "--model",
        s(&model),
        "--image",
        s(&data(&format!("{f1}.png"))),
        "--image",
        s(&data(&format!("{f2}.png"))),
        "--strokes",
        s(&data(&format!("{f1}_strokes.png"))),
        "--out-dir",
        s(&dir),
    ]);
    assert!(
        ok && out.lines().any(|l| l.starts_with("1. "))
            && ["untaught", "unpainted", "unsure"].iter().any(|w| out.contains(&format!(": {w}, "))),
        "{out}"
    );
    let strokes = image::open(data(&format!("{f1}_strokes.png"))).unwrap().to_luma8();
    for line in out.lines().filter(|l| l.contains(&format!("{f1}.png: "))) {
        let b: Vec<u32> = line
            .split("box (")
            .nth(1)
            .unwrap()
            .split(&['(', ')', ',', '-', ' '][..])
            .filter_map(|t| t.parse().ok())
            .take(4)
            .collect();
        let stroked = (b[1]..b[3])
            .flat_map(|y| (b[0]..b[2]).map(move |x| (x, y)))
            .filter(|&(x, y)| strokes.get_pixel(x, y).0[0] != 0)
            .count();
        let area = ((b[2] - b[0]) * (b[3] - b[1])) as usize;
        assert!(stroked * 20 < area, "a suggestion on what was stroked ({stroked} of {area} px): {line}");
    }
    let boxed = image::open(dir.join(format!("{f2}_suggest.png"))).unwrap().to_rgb8();
    assert_eq!(boxed.dimensions(), (640, 480));

    // `classify` of the second frame on `device`, into `out_dir`, with `extra` arguments.
    let frame2 = data(&format!("{f2}.png"));
    let classify = |device: &str, out_dir: &Path, extra: &[&str]| {
        let mut args = vec!["classify", "--device", device, "--model", s(&model), "--image", s(&frame2)];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out-dir", s(out_dir)]);
        run(&args)
    };
    let labels_in = |d: &Path| image::open(d.join(format!("{f2}_labels.png"))).unwrap().to_luma8();
    let (ok, out) = classify("cpu", &dir, &[]);
    assert!(ok && out.contains("labelling on the CPU"), "{out}");
    let labels = labels_in(&dir);
    let overlay = image::open(dir.join(format!("{f2}_overlay.png"))).unwrap().to_rgb8();
    assert_eq!((labels.dimensions(), overlay.dimensions()), ((640, 480), (640, 480)));
    // The bottom of the frame is carpet (drivable, 1), the top hard floor (obstacle, 2).
    assert_eq!(labels.get_pixel(320, 460).0[0], 1);
    assert_eq!(labels.get_pixel(100, 60).0[0], 2);
    // Every pixel is drivable, obstacle or untaught (255); a lower threshold leaves more of
    // the frame untaught, and says so.
    let untaught = |l: &image::GrayImage| l.pixels().filter(|p| p.0[0] == 255).count();
    assert!(labels.pixels().all(|p| matches!(p.0[0], 1 | 2 | 255)));
    assert!(out.contains("% untaught ->"), "{out}");
    let strict = dir.join("strict");
    let (ok, out) = classify("cpu", &strict, &["--untaught-novelty", "0.5"]);
    assert!(ok, "{out}");
    let (loose, strict) = (untaught(&labels), untaught(&labels_in(&strict)));
    assert!(strict > loose + 1000, "{strict} vs {loose}");
    // The GPU path (Mesa's lavapipe in CI) writes the same labels.
    let gpu_dir = dir.join("gpu");
    let (ok, out) = classify("gpu", &gpu_dir, &[]);
    assert!(ok && out.contains("labelling on the GPU"), "{out}");
    assert_eq!(labels_in(&gpu_dir), labels, "GPU labels differ from the CPU's");
    let (ok, out) = classify("cuda", &gpu_dir, &[]);
    assert!(!ok && out.contains("expected cpu, gpu or auto"), "{out}");

    let curve = dir.join("curve");
    let (ok, out) = run(&[
        "eval",
        "--model",
        s(&model),
        "--image",
        s(&data(&format!("{f2}.png"))),
        "--truth",
        s(&data(&format!("{f2}_truth.png"))),
        "--curve",
        s(&curve),
        "--train-image",
        s(&data(&format!("{f1}.png"))),
        "--train-strokes",
        s(&data(&format!("{f1}_strokes.png"))),
    ]);
    assert!(ok, "{out}");
    let acc: f64 = out
        .split("accuracy ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!(acc > 0.94, "{out}");
    let csv = std::fs::read_to_string(curve.with_extension("csv")).unwrap();
    assert!(csv.starts_with("labelled_pixels,mean_iou,accuracy\n") && csv.lines().count() >= 7, "{csv}");
    assert_eq!(image::open(curve.with_extension("png")).unwrap().to_rgb8().dimensions(), (900, 560));

    // Bad input is a clear error, not a crash.
    let (ok, out) = run(&[
        "classify",
        "--model",
        s(&data(&format!("{f2}.png"))),
        "--image",
        s(&data(&format!("{f2}.png"))),
        "--out-dir",
        s(&dir),
    ]);
    assert!(!ok && out.contains("not a terrain_nav model file"), "{out}");
    // The paper's network runs on the shipped distilled weights; weights of another backbone
    // are refused, naming both.
    let paper_model = dir.join("paper.json");
    let (ok, out) = run(&[
        "train",
        "--backbone",
        "paper",
        "--image",
        s(&data(&format!("{f1}.png"))),
        "--strokes",
        s(&data(&format!("{f1}_strokes.png"))),
        "--out",
        s(&paper_model),
    ]);
    assert!(ok && out.contains("trained (regions recipe) on"), "{out}");
    let weights =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/efficientnet-lite0-blocks8.safetensors");
    let (ok, out) = run(&[
        "train",
        "--backbone",
        "paper",
        "--weights",
        s(&weights),
        "--image",
        s(&data(&format!("{f1}.png"))),
        "--strokes",
        s(&data(&format!("{f1}_strokes.png"))),
        "--out",
        s(&paper_model),
    ]);
    assert!(!ok && out.contains("weights are for \"efficientnet-lite0\", not \"paper\""), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `train-paper` and `distil` as a user runs them on a fresh clone, small: a two-class folder
/// of floor crops (one iteration), and distillation on one frame (a few steps); each writes
/// weights `classify --backbone paper` runs on.
#[test]
fn train_paper_and_distil_write_weights_the_classifier_loads() {
    let dir = std::env::temp_dir().join(format!("terrain_cli_paper_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let f1 = "frame_20121214T142255.814212";
    let img = image::open(data(&format!("{f1}.png"))).unwrap().to_rgb8();
    for (class, y) in [("far", 40u32), ("near", 400)] {
        std::fs::create_dir_all(dir.join("folder").join(class)).unwrap();
        for i in 0..6u32 {
            image::imageops::crop_imm(&img, 40 + 90 * i, y, 64, 64)
                .to_image()
                .save(dir.join("folder").join(class).join(format!("{i}.png")))
                .unwrap();
        }
    }
    let (ok, out) = run(&[
        "train-paper",
        "--train",
        s(&dir.join("folder")),
        "--out",
        s(&dir.join("run")),
        "--iterations",
        "1",
        "--batch",
        "4",
        "--device",
        "cpu",
    ]);
    assert!(ok && out.contains("iteration 1: lr 0.00884") && out.contains("1 iterations done"), "{out}");
    // Run again with one more iteration: it resumes (iteration 2 only).
    let (ok, out) = run(&[
        "train-paper",
        "--train",
        s(&dir.join("folder")),
        "--out",
        s(&dir.join("run")),
        "--iterations",
        "2",
        "--batch",
        "4",
        "--device",
        "cpu",
    ]);
    assert!(ok && !out.contains("iteration 1:") && out.contains("iteration 2: lr 0.00849"), "{out}");

    std::fs::create_dir_all(dir.join("frames")).unwrap();
    std::fs::copy(data(&format!("{f1}.png")), dir.join("frames/a.png")).unwrap();
    let distilled = dir.join("distilled.safetensors");
    let (ok, out) =
        run(&["distil", "--images", s(&dir.join("frames")), "--out", s(&distilled), "--steps", "3", "--crops", "2"]);
    assert!(ok && out.contains("2 frames, 3 steps"), "{out}");
    for weights in [dir.join("run/paper.safetensors"), distilled] {
        let (ok, out) = run(&[
            "train",
            "--backbone",
            "paper",
            "--weights",
            s(&weights),
            "--image",
            s(&data(&format!("{f1}.png"))),
            "--strokes",
            s(&data(&format!("{f1}_strokes.png"))),
            "--out",
            s(&dir.join("m.json")),
        ]);
        assert!(ok, "{}: {out}", weights.display());
        let (ok, out) = run(&[
            "classify",
            "--device",
            "cpu",
            "--backbone",
            "paper",
            "--weights",
            s(&weights),
            "--model",
            s(&dir.join("m.json")),
            "--image",
            s(&data(&format!("{f1}.png"))),
            "--out-dir",
            s(&dir.join("labels")),
        ]);
        assert!(ok, "{}: {out}", weights.display());
    }
    let (ok, out) =
        run(&["train-paper", "--train", s(&dir.join("nothing")), "--out", s(&dir.join("run2")), "--device", "cpu"]);
    assert!(!ok && out.contains("nothing"), "{out}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_sample_bag_runs_offline_every_frame_labelled_and_mapped_the_same_twice() {
    let (bag, truth_dir) = terrain_replay::sample::ensure_sample(|_, _| {}).unwrap();
    let truth = terrain_sim::truth::TruthSet::open(&truth_dir).unwrap();
    let dir = std::env::temp_dir().join(format!("terrain_run_bag_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("model.json");
    terrain_replay::sample::teach_model(&bag, &truth, 20).unwrap().save(&model).unwrap();
    let (x, y) = terrain_replay::sample::sample_goal();
    let goal = format!("{x},{y}");
    let outs: Vec<_> = (0..2)
        .map(|k| {
            let out = dir.join(format!("run{k}"));
            let (ok, text) = run(&[
                "run",
                "--bag",
                s(&bag),
                "--out",
                s(&out),
                "--model",
                s(&model),
                "--goal",
                &goal,
                "--seconds",
                "4",
            ]);
            assert!(ok, "{text}");
            eprintln!("{text}");
            out
        })
        .collect();
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (summary(&outs[0]), summary(&outs[1]));
    let n = |t: &str| a["published"][t].as_u64().unwrap_or(0);
    let clouds = n("/stereo/points2");
    assert!(clouds >= 38, "{clouds} clouds from 4 s of 10 Hz stereo: {a}");
    assert_eq!(n("/stereo_ground/labelled_cloud"), clouds, "every cloud labelled by height: {a}");
    assert_eq!(n("/terrain_classifier/labels"), clouds, "every frame classified: {a}");
    assert!(n("/terrain_costmap/costmap") + 2 >= clouds, "a map per cloud once tf is in: {a}");
    assert!(n("/terrain_planner/path") > 0 && n("/cmd_vel") > 0, "{a}");
    assert_eq!(a["published"], b["published"], "the same outputs on the second run");
    let (ma, mb) =
        (std::fs::read(outs[0].join("costmap.png")).unwrap(), std::fs::read(outs[1].join("costmap.png")).unwrap());
    assert!(ma == mb, "the two runs' last cost maps differ");
    // The map holds free ground and obstacles, and the overlay and path are written.
    let map = image::load_from_memory(&ma).unwrap().to_rgb8();
    use terrain_core::raster::cost_colour;
    let (free_px, lethal_px) = (cost_colour(terrain_core::cost::FREE), cost_colour(terrain_core::cost::LETHAL));
    let (free, lethal) =
        map.pixels().fold((0, 0), |(f, l), p| (f + (p.0 == free_px) as usize, l + (p.0 == lethal_px) as usize));
    assert!(free > 1000 && lethal > 20, "free {free}, lethal {lethal} pixels");
    assert!(outs[0].join("overlay.png").is_file() && outs[0].join("path.csv").is_file());
    std::fs::remove_dir_all(&dir).ok();
}

/// `terrain_nav geometry --bags` makes bags of the real pairs (the PCL road pair parked for 2 s,
/// its nominal mount in /tf); `terrain_nav run --bag` on one labels every frame on a plane the
/// mount agrees with, and the summary lists every warning with its text. A parameter file sets
/// the stages' parameters as `rosparam load` would, and a name no stage reads is refused.
#[test]
fn a_real_stereo_bag_runs_offline_on_the_mounts_plane() {
    let dir = std::env::temp_dir().join(format!("terrain_real_bag_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let (ok, text) = run(&["geometry", "--data", s(&data), "--bags", s(&dir), "--frames", "20"]);
    assert!(ok, "{text}");
    assert!(text.contains("| pcl_road | sgbm half-size + noise-aware plane and threshold (default) |"), "{text}");
    let bag = dir.join("pcl_road.bag");
    let params = dir.join("params.yaml");
    std::fs::write(&params, "stereo_ground:\n  obstacle_height_m: 0.06\nterrain_costmap:\n  size_m: 20.0\n").unwrap();
    let out = dir.join("run");
    let (ok, text) = run(&["run", "--bag", s(&bag), "--out", s(&out), "--params", s(&params)]);
    assert!(ok, "{text}");
    assert!(text.contains("~stereo_ground/obstacle_height_m = 0.06 (set)"), "{text}");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let n = |t: &str| summary["published"][t].as_u64().unwrap_or(0);
    assert_eq!((n("/stereo/points2"), n("/stereo_ground/labelled_cloud")), (20, 20), "{summary}");
    assert!(n("/terrain_costmap/costmap") >= 18, "{summary}");
    let texts: Vec<&str> =
        summary["warning_texts"].as_array().unwrap().iter().map(|w| w["text"].as_str().unwrap()).collect();
    assert!(summary["warnings"].as_u64().unwrap() as usize >= texts.len(), "{summary}");
    assert!(!texts.iter().any(|t| t.starts_with("stereo_ground")), "the plane is believed on every frame: {texts:?}");
    // A mount 2.2 m up (it is 1.5): every frame is a WARN naming both planes, in the summary.
    let mut scenes = terrain_yardstick::stereo_scenes::load(&data).unwrap();
    let mut road = scenes.remove(0);
    road.mount.2 = 2.2;
    let wrong = road.write_bag(&dir.join("wrong_mount.bag"), 5, 10.0).unwrap();
    let (ok, text) = run(&["run", "--bag", s(&wrong), "--out", s(&dir.join("wrong"))]);
    assert!(ok, "{text}");
    assert!(
        text.contains("stereo_ground: WARN: fitted plane not believed:")
            && text.contains("where the mount says 2.20 m"),
        "{text}"
    );
    // A typo is refused, naming it.
    std::fs::write(&params, "stereo_ground:\n  obstacle_hieght_m: 0.06\n").unwrap();
    let (ok, text) = run(&["run", "--bag", s(&bag), "--out", s(&out), "--params", s(&params)]);
    assert!(!ok && text.contains("no stage reads [\"stereo_ground/obstacle_hieght_m\"]"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The yardstick as a user runs it, in two-rounds' two peers, on two real scenes (one frame,
/// and a drive; the project's port of the strokes): each table.txt says how it was taught,
/// tables of different modes looking alike otherwise, and its labels score well.
#[test]
fn yardstick_tables_say_how_they_were_taught() {
    let real = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/real_terrain");
    for (mode, says) in [
        ("two-draws", "taught in two draws (the second half anywhere, another seed)"),
        ("two-rounds-oracle", "taught in two rounds (the second inside round one's mistakes)"),
    ] {
        let out_dir = std::env::temp_dir().join(format!("terrain_cli_yardstick_{mode}_{}", std::process::id()));
        let (street, track) = (real.join("wvn_street"), real.join("orfd_dirt_track"));
        let (ok, out) = run(&[
            "yardstick",
            s(&street),
            s(&track),
            "--no-baseline",
            "--budgets",
            "1",
            "--seeds",
            "0",
            "--teaching",
            mode,
            "--out",
            s(&out_dir),
        ]);
        assert!(ok, "{out}");
        let table = std::fs::read_to_string(out_dir.join("table.txt")).unwrap();
        let first = table.lines().next().unwrap();
        assert!(first.starts_with("yardstick: 2 scenes, 7 frames") && first.contains(says), "{table}");
        let row = table.lines().find(|l| l.trim_start().starts_with("1 %")).unwrap();
        let mean: f64 = row.split_whitespace().nth(3).unwrap().parse().unwrap();
        assert!(mean > 0.8, "{mode}: {table}");
        std::fs::remove_dir_all(&out_dir).ok();
    }
    let (ok, out) = run(&["yardstick", s(&real), "--teaching", "three-rounds"]);
    assert!(!ok && out.contains("two-draws, two-rounds-oracle or two-frames"), "{out}");
}

//! Dense terrain classification, measured against a peer in the same run:
//! - dense features of a 640×480 and a 1280×720 frame (EfficientNet-Lite0 stem + blocks 0-7): ours vs ONNX
//!   Runtime on the same truncated network built from the same weights (`benches/onnx_peer.py`),
//!   at the same thread count, taking turns over five rounds (on the same core for one
//!   thread), with the outputs' agreement checked;
//! - training a model on 10 000 stroked pixels of the frame, one thread, under the paper's
//!   recipe (the head alone) and the regions recipe (segments, spread strokes, head; target
//!   under 1 s);
//! - full classify latency per frame under both recipes, and the regions recipe's cost against
//!   the paper's in the same run (features + head + novelty + per-pixel labels; for regions also
//!   the superpixels, their descriptors and the smoothing).
//!
//!   cargo bench -p terrain_learn --bench dense
//!   (the peer needs `python3 -m venv .bench-venv && .bench-venv/bin/pip install -r benches/requirements.txt`)

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use terrain_features::backbone::{default_weights, Backbone, EfficientNetFeatures};
use terrain_features::efficientnet::EfficientNetLite0;
use terrain_learn::classify::{classify, Abstain};
use terrain_learn::head::Head;
use terrain_learn::model::{default_classes, Model};
use terrain_learn::training_samples::Samples;
use terrain_learn::{FrameFeatures, Recipe};
use terrain_sim::render::render;
use terrain_sim::scene::Scene;
use terrain_sim::{ground_from_base, SimConfig};

fn median(mut v: Vec<Duration>) -> f64 {
    v.sort();
    v[v.len() / 2].as_secs_f64() * 1e3
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> f64 {
    f();
    median(
        (0..runs)
            .map(|_| {
                let t0 = Instant::now();
                std::hint::black_box(f());
                t0.elapsed()
            })
            .collect(),
    )
}

/// Runs the calling thread on `core` alone.
fn pin_to(core: usize) {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within it for a core
    // number below the machine's count.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn main() {
    // As the nodes run (ONNX Runtime keeps its own arena of buffers between runs).
    terrain_core::allocator::keep_freed_buffers();
    let cfg = SimConfig::default();
    let scene = Scene::generate(cfg.seed, cfg.speed_mps * cfg.duration_s);
    // The sample's camera, and an HD one (#37: 1280x720, the same field of view).
    let hd = SimConfig { width: 1280, height: 720, focal_px: cfg.focal_px * 2.0, ..cfg.clone() };
    let frame_of = |c: &SimConfig| {
        let g = ground_from_base(&scene, c, 5.0) * c.base_from_camera() * c.camera_from_optical(false);
        render(&scene, &c.stereo().left, &g, c.seed)
    };
    let view = frame_of(&cfg);
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let weights_path = default_weights();
    let bb = EfficientNetFeatures::load(&weights_path).unwrap();
    let w8 = terrain_features::weights::load(&weights_path).unwrap();
    let net = EfficientNetLite0::from_weights(&w8.tensors, 8).unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.bench-venv/bin/python3");
    let python = if venv.exists() { venv.display().to_string() } else { "python3".into() };
    let mut peer_version = String::new();
    for size in [&cfg, &hd] {
        let frame = if size.width == cfg.width { view.rgb.clone() } else { frame_of(size).rgb };
        let (w, h) = (size.width as usize, size.height as usize);
        let input = EfficientNetLite0::input(&frame, w, h);
        println!("dense features, {w}x{h} frame, EfficientNet-Lite0 stem + blocks 0-7 (taps 0, 2, 4, 7):");
        const ROUNDS: usize = 5;
        for threads in [1, cores] {
            let dir = std::env::temp_dir().join(format!("terrain_bench_{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let img = dir.join("frame.rgb");
            std::fs::write(&img, &frame).unwrap();
            let prefix = dir.join("peer");
            let mut rounds: Vec<(f64, f64)> = Vec::new();
            let mut worst: f32 = 0.0;
            let mut failed = None;
            for round in 0..ROUNDS {
                let core = (threads == 1).then_some(round % cores);
                let mut pool = rayon::ThreadPoolBuilder::new().num_threads(threads);
                if let Some(core) = core {
                    pool = pool.start_handler(move |_| pin_to(core));
                }
                let ours = pool.build().unwrap().install(|| time(10, || net.features_at(&input, &[0, 2, 4, 7])));
                let mut peer = Command::new("taskset");
                match core {
                    Some(core) => peer.args(["-c", &core.to_string(), &python]),
                    None => peer.args(["-c", &format!("0-{}", cores - 1), &python]),
                };
                let peer = peer
                    .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benches/onnx_peer.py"))
                    .args([
                        weights_path.to_str().unwrap(),
                        img.to_str().unwrap(),
                        &w.to_string(),
                        &h.to_string(),
                        &threads.to_string(),
                        "10",
                        prefix.to_str().unwrap(),
                    ])
                    .output();
                match peer {
                    Ok(o) if o.status.success() => {
                        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
                        rounds.push((ours, j["median_ms"].as_f64().unwrap()));
                        peer_version = j["onnxruntime"].to_string();
                    }
                    Ok(o) => {
                        failed = Some(format!(
                            "peer failed: {}",
                            String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")
                        ));
                        rounds.push((ours, f64::NAN));
                    }
                    Err(e) => {
                        failed = Some(format!("peer unavailable ({e})"));
                        rounds.push((ours, f64::NAN));
                    }
                }
                if failed.is_some() {
                    break;
                }
            }
            if let Some(why) = failed {
                println!("  {threads} thread(s): ours {:7.1} ms; {why}", rounds[0].0);
                std::fs::remove_dir_all(&dir).ok();
                continue;
            }
            // Agreement: the worst relative error over each tap (the peer's last outputs).
            let ours_maps = net.features_at(&input, &[0, 2, 4, 7]);
            for (t, m) in [0, 2, 4, 7].iter().zip(&ours_maps) {
                let raw = std::fs::read(format!("{}.tap{t}.f32", prefix.display())).unwrap();
                let theirs: Vec<f32> = raw.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
                assert_eq!(theirs.len(), m.data.len(), "tap {t} sizes");
                let scale = theirs.iter().map(|v| v.abs()).fold(0.0f32, f32::max).max(1e-6);
                worst = worst.max(m.data.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max) / scale);
            }
            let each: Vec<String> = rounds.iter().map(|(o, p)| format!("{o:.1}/{p:.1}")).collect();
            let mut ratios: Vec<f64> = rounds.iter().map(|(o, p)| p / o).collect();
            ratios.sort_by(f64::total_cmp);
            println!(
            "  {threads} thread(s), ours/onnxruntime {peer_version} [ms] by round: {}; ratio onnxruntime/ours = {:.2}x (median of rounds, {:.2}-{:.2}); max |diff| / max |value| = {worst:.1e}",
            each.join(", "),
            ratios[ratios.len() / 2],
            ratios[0],
            ratios[ratios.len() - 1]
        );
            std::fs::remove_dir_all(&dir).ok();
        }
    }

    // Training: 10 000 stroked pixels of this frame (5 000 a class), two classes, one thread.
    let grid = bb.features(&view.rgb, w, h);
    let mask: Vec<u8> = view
        .class
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            if k % 7 != 0 {
                0
            } else if c == 1 || c == 2 || c == 4 {
                1
            } else if c == 0 {
                0
            } else {
                2
            }
        })
        .collect();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let mut classify_ms = Vec::new();
    for recipe in [Recipe::Pixels, Recipe::default()] {
        let frame = FrameFeatures::new(&recipe, grid.clone(), &view.rgb, w, h);
        let mut samples = Samples::default();
        samples.add_frame(&frame, &mask, 5000);
        let head_ms = one.install(|| time(10, || Head::train(&samples, None, &recipe.train_options()).unwrap()));
        let fit_ms = one.install(|| time(5, || Model::fit(&bb, &samples, default_classes(), None).unwrap()));
        let describe_ms = one.install(|| time(5, || FrameFeatures::new(&recipe, grid.clone(), &view.rgb, w, h)));
        println!(
            "{} recipe: {} samples x {} values from 10 000 stroked pixels; one thread: head {head_ms:.1} ms, whole model (standardise, head, novelty) {fit_ms:.1} ms, describing the frame beyond the backbone {describe_ms:.1} ms (target: all under 1 s)",
            recipe.name(),
            samples.len(),
            samples.dim
        );
        let mut model = Model::fit(&bb, &samples, default_classes(), None).unwrap();
        // #36: the untaught threshold, calibrated on the stroked frame as `train` does.
        let calibrate_ms = one.install(|| time(5, || model.clone().calibrate_untaught(&[&frame])));
        model.calibrate_untaught(&[&frame]);
        println!(
            "  calibrating the untaught threshold on the stroked frame, one thread: {calibrate_ms:.1} ms (threshold {:.2})",
            model.novelty.untaught
        );
        for threads in [1, cores] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            // Taking turns: every pixel a class (before #36), then untaught at the model's threshold.
            let (mut every, mut untaught) = (Vec::new(), Vec::new());
            for _ in 0..5 {
                for (abstain, out) in [(Abstain::default(), &mut every), (Abstain::of(&model), &mut untaught)] {
                    out.push(pool.install(|| {
                        time(1, || {
                            classify(&model, &FrameFeatures::describe(&bb, &model.recipe, &view.rgb, w, h), abstain)
                        })
                    }));
                }
            }
            let med = |mut v: Vec<f64>| {
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let (ms, with_untaught) = (med(every), med(untaught));
            println!(
                "  full classify of a 640x480 frame, {threads} thread(s): median {ms:.1} ms ({:.1} Hz); with untaught {with_untaught:.1} ms: {:.3}x the time",
                1000.0 / ms,
                with_untaught / ms
            );
            classify_ms.push((recipe.name(), threads, ms));
        }
    }
    for threads in [1, cores] {
        let of = |name: &str| classify_ms.iter().find(|c| c.0 == name && c.1 == threads).map(|c| c.2).unwrap();
        println!("regions recipe / paper's recipe, {threads} thread(s): {:.2}x the time", of("regions") / of("pixels"));
    }
}

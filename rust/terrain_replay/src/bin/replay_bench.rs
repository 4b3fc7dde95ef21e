//! End-to-end benchmark of the whole graph on a drive (the sample bag, 640x480 stereo at 10 Hz,
//! unless `--bag` names another): the
//! taught model pushed, a goal given, the bag replayed at each rate; per stage how many of the
//! bag's frames it finished and how late (wall time at `rosbag record` between a frame's
//! camera_info and the stage's verdict on that frame — its `/diagnostics` entry, or the path —
//! p50/p99), per node its own processing time from `/diagnostics`, and the CPU the graph's
//! processes and the whole machine used while the bag played (`terrain_replay::cpu`). Only
//! small topics are recorded so the recorder does not eat the CPU it measures. The peer,
//! measured in the same run, is Debian's stereo_image_proc (through stereo_monitor's verdict on
//! its points2): each stage's latency is printed as a ratio of that. The graphs run one after
//! the other in the same run, each `--runs` times per rate: `debian`, separate nodes with
//! Debian's stereo_image_proc, and `process`, the whole graph in one process (terrain_perception,
//! `one_process:=true`, stereo by terrain_stereo); `terrain`, separate nodes with terrain_stereo
//! (`stereo_in_process:=true`), on request.
//!
//!   cargo build --release --workspace --bins && ./target/release/replay_bench [--rates 1.0,1.5 --runs 3 --out target/bench --backbone efficientnet-lite0/2 --graphs debian,process,terrain]

use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use terrain_bag::BagReader;
use terrain_nodes::{stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap};
use terrain_replay::{replay_measured, sample, Graph, ReplayOptions};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::diagnostic_msgs::DiagnosticArray;
use terrain_ros::msgs::sensor_msgs::CameraInfo;
use terrain_ros::msgs::std_msgs::Header;
use terrain_sim::truth::TruthSet;

/// Stages in graph order: the diagnostic name (or topic) that marks a frame done, and its node.
const STAGES: &[(&str, &str)] = &[
    (stereo_monitor::DIAGNOSTIC, "stereo_image_proc (peer)"),
    (stereo_ground::DIAGNOSTIC, "stereo_ground"),
    (terrain_classifier::DIAGNOSTIC, "terrain_classifier"),
    (terrain_costmap::DIAGNOSTIC, "terrain_costmap"),
    ("/terrain_planner/path", "terrain_planner"),
];
const CAMERA: &str = "/stereo/left/camera_info";
const USAGE: &str = "usage: replay_bench [--bag X.bag [--model M.json] [--goal X,Y]] [--rates 1.0,1.5] [--runs 1] \
                     [--out target/bench] [--backbone efficientnet-lite0] [--graphs debian,process[,terrain]]
  bag: a drive (default: the sample); the model is taught on its truth (<stem>_truth/, as
  `terrain_nav sim` writes it) unless --model gives one; the goal is the sample's for the sample;
  rates: replay speed multipliers (1.0 is the bag's own rate); runs: replays per rate and graph;
  graphs: debian (separate nodes, Debian's stereo_image_proc), process (one process, its own
  stereo), terrain (separate nodes, terrain_stereo)";

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<()> {
    let mut rates = vec![1.0, 1.5];
    let mut out = PathBuf::from("target/bench");
    let mut backbone = "efficientnet-lite0".to_string();
    let mut graphs = vec![Graph::StereoImageProc, Graph::OneProcess];
    let mut runs = 1usize;
    let (mut bag, mut model, mut goal): (Option<PathBuf>, Option<PathBuf>, Option<(f64, f64)>) = (None, None, None);
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--rates" => {
                rates = it.next().context("--rates R1,R2")?.split(',').map(|r| r.parse()).collect::<Result<_, _>>()?
            }
            "--out" => out = it.next().context("--out DIR")?.into(),
            "--bag" => bag = Some(it.next().context("--bag X.bag")?.into()),
            "--model" => model = Some(it.next().context("--model M.json")?.into()),
            "--goal" => {
                let g = it.next().context("--goal X,Y")?;
                let (x, y) = g.split_once(',').context("--goal X,Y in metres in odom")?;
                goal = Some((x.trim().parse()?, y.trim().parse()?));
            }
            "--backbone" => backbone = it.next().context("--backbone NAME")?,
            "--runs" => runs = it.next().context("--runs N")?.parse()?,
            "--graphs" => {
                graphs = it
                    .next()
                    .context("--graphs debian,process,terrain")?
                    .split(',')
                    .map(|g| Graph::by_name(g).map_err(|e| anyhow::anyhow!("--graphs: {e}")))
                    .collect::<Result<_>>()?
            }
            "--bench" => {} // cargo bench passes it
            "--help" | "-h" => {
                println!("{USAGE}");
                return Ok(());
            }
            _ => anyhow::bail!("unknown argument {a:?}\n{USAGE}"),
        }
    }
    // roslaunch runs target/release's node binaries, which building this bench does not rebuild.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = root.canonicalize().unwrap_or(root);
    let stale = terrain_replay::freshness::stale_nodes(&root);
    if !stale.is_empty() {
        let list: Vec<String> = stale.iter().map(|s| s.to_string()).collect();
        anyhow::bail!(
            "the nodes roslaunch would run are not built from these sources ({}): build them first with \
             cargo build --release --workspace --bins",
            list.join("; ")
        );
    }
    std::fs::create_dir_all(&out)?;
    let (bag, truth_dir, goal) = match bag {
        None => {
            let (bag, truth) = sample::ensure_sample(|_, _| {})?;
            (bag, truth, goal.or(Some(sample::sample_goal())))
        }
        Some(bag) => {
            let stem = bag.file_stem().context("--bag: a file")?.to_string_lossy().to_string();
            let truth = bag.with_file_name(format!("{stem}_truth"));
            // A simulated drive's goal by the sample's rule, from the drive's own config.
            let simulated = TruthSet::open(&truth)
                .ok()
                .and_then(|t| serde_json::from_value::<terrain_sim::SimConfig>(t.meta["config"].clone()).ok());
            (bag.clone(), truth, goal.or(simulated.as_ref().map(sample::goal_for)))
        }
    };
    let model = match model {
        Some(m) => m,
        None => {
            let m = out.join("bench_model.json");
            let truth = TruthSet::open(&truth_dir)
                .with_context(|| format!("{}: no truth to teach on; give --model", truth_dir.display()))?;
            sample::teach_model_on(&bag, &truth, sample::TEACH_FRAME, &backbone)?.save(&m)?;
            m
        }
    };
    // The drive's frames, rate and image size, from its left images and camera_info.
    let (mut frames, mut first_s, mut last_s, mut size) = (0usize, f64::NAN, f64::NAN, (0u32, 0u32));
    for m in BagReader::open(&bag)? {
        let m = m?;
        if m.topic == terrain_sim::topics::LEFT_IMAGE {
            let t = m.time.sec as f64 + m.time.nsec as f64 * 1e-9;
            first_s = if frames == 0 { t } else { first_s };
            last_s = t;
            frames += 1;
        } else if m.topic == CAMERA && size == (0, 0) {
            let info: CameraInfo = decode(&m.data)?;
            size = (info.width, info.height);
        }
    }
    anyhow::ensure!(frames > 1, "{}: fewer than two frames on {}", bag.display(), terrain_sim::topics::LEFT_IMAGE);
    let bag_hz = (frames - 1) as f64 / (last_s - first_s);
    let topics = [CAMERA, "/diagnostics", "/terrain_planner/path"];
    let mut report = serde_json::Map::new();
    for (rate, graph, run) in
        rates.iter().flat_map(|&r| graphs.iter().flat_map(move |&g| (0..runs).map(move |k| (r, g, k))))
    {
        let graph_name = graph.name();
        let work = out.join(format!("replay_{rate}_{graph_name}_{run}"));
        if work.exists() {
            std::fs::remove_dir_all(&work)?;
        }
        let opts = ReplayOptions {
            rate,
            push_model: Some(&model),
            goal,
            backbone: &backbone,
            graph,
            ..ReplayOptions::new(&bag, &work, &topics)
        };
        let (recorded, cpu) = replay_measured(&opts, |s| eprintln!("[bench {rate}x] {s}"))?;
        // Wall time [s] each frame's camera_info reached the recorder, by stamp; then each
        // stage's first verdict on the frame.
        let mut camera_at: BTreeMap<(u32, u32), f64> = BTreeMap::new();
        let mut done: BTreeMap<(&str, (u32, u32)), f64> = BTreeMap::new();
        let mut processing: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for m in BagReader::open(&recorded)? {
            let m = m?;
            let at = m.time.sec as f64 + m.time.nsec as f64 * 1e-9;
            let stamp_of = |h: &Header| (h.stamp.sec, h.stamp.nsec);
            match m.topic.as_str() {
                CAMERA => {
                    camera_at.entry(stamp_of(&decode::<Header>(&m.data)?)).or_insert(at);
                }
                "/diagnostics" => {
                    let d: DiagnosticArray = decode(&m.data)?;
                    for s in &d.status {
                        if let Some(&(stage, _)) = STAGES.iter().find(|x| x.0 == s.name && s.level == 0) {
                            done.entry((stage, stamp_of(&d.header))).or_insert(at);
                        }
                        if let Some(ms) =
                            s.values.iter().find(|k| k.key == "latency_ms").and_then(|k| k.value.parse::<f64>().ok())
                        {
                            processing.entry(s.name.clone()).or_default().push(ms);
                        }
                    }
                }
                topic => {
                    if let Some(&(stage, _)) = STAGES.iter().find(|x| x.0 == topic) {
                        done.entry((stage, stamp_of(&decode::<Header>(&m.data)?))).or_insert(at);
                    }
                }
            }
        }
        let mut latency: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        for ((stage, stamp), at) in &done {
            if let Some(cam) = camera_at.get(stamp) {
                latency.entry(stage).or_default().push((at - cam) * 1e3);
            }
        }
        let input_hz = bag_hz * rate;
        println!("replay at {rate}x ({input_hz:.0} Hz camera, {frames} frames, {}x{}), {}, run {}, classifier backbone {backbone}, this machine ({} cores):", size.0, size.1, graph.describe(), run + 1, std::thread::available_parallelism().map_or(0, |n| n.get()));
        let peer = percentile(latency.get_mut(STAGES[0].0).map_or(&mut [][..], |v| &mut v[..]), 0.5);
        let mut rows = Vec::new();
        for &(stage, who) in STAGES {
            let who = if graph != Graph::StereoImageProc && stage == STAGES[0].0 { "terrain_stereo" } else { who };
            let v = latency.entry(stage).or_default();
            let n = v.len();
            let (p50, p99) = (percentile(v, 0.5), percentile(v, 0.99));
            println!("  {who:<26} {n:>4}/{frames} frames ({:>5.1} Hz)  camera → done p50 {p50:>5.0} ms  p99 {p99:>5.0} ms  ({:.2}x the peer's p50)", n as f64 / frames as f64 * input_hz, p50 / peer);
            rows.push(serde_json::json!({ "stage": who, "marker": stage, "frames": n, "of": frames, "latency_p50_ms": p50, "latency_p99_ms": p99, "ratio_to_peer_p50": p50 / peer }));
        }
        for (name, v) in processing.iter_mut() {
            let (p50, p99) = (percentile(v, 0.5), percentile(v, 0.99));
            println!("  processing in {name:<30} p50 {p50:>6.1} ms  p99 {p99:>6.1} ms  ({} samples)", v.len());
            rows.push(serde_json::json!({ "node": name, "processing_p50_ms": p50, "processing_p99_ms": p99 }));
        }
        // Where the CPU went while the bag played: a stage that drops frames while the machine
        // has idle cores is held up by its own critical path, not by the others' work.
        let busiest: Vec<String> = cpu
            .processes
            .iter()
            .filter(|(_, cores)| *cores >= 0.005)
            .take(3)
            .map(|(name, cores)| format!("{name} {cores:.2}"))
            .collect();
        let per_frame_ms = cpu.graph_cores() * cpu.wall_s / frames as f64 * 1e3;
        println!(
            "  CPU while the bag played ({:.1} s): the graph's processes {:.2} cores ({}), {per_frame_ms:.0} ms a camera frame; the machine {:.2} of {} cores busy",
            cpu.wall_s,
            cpu.graph_cores(),
            busiest.join(", "),
            cpu.machine_busy_cores,
            cpu.machine_cores
        );
        rows.push(serde_json::json!({
            "cpu_window_s": cpu.wall_s,
            "graph_cores": cpu.graph_cores(),
            "graph_cpu_ms_per_frame": per_frame_ms,
            "machine_busy_cores": cpu.machine_busy_cores,
            "machine_cores": cpu.machine_cores,
            "processes_cores": cpu.processes.iter().map(|(n, c)| serde_json::json!([n, c])).collect::<Vec<_>>(),
        }));
        report.insert(format!("{backbone} {rate} {graph_name} run {}", run + 1), rows.into());
    }
    let path = out.join("replay_bench.json");
    terrain_core::atomic::write_atomic(&path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    println!("wrote {}", path.display());
    Ok(())
}

//! The main job: replay the sample bag (simulated on first use) through the terrain_nav ROS
//! graph on a private roscore, then print a summary and write PNG snapshots to the output folder.
//!
//!   terrain_demo [--out out] [--bag B --truth T] [--rate 1.0] [--goal X,Y] [--graph process|debian|terrain] [--keep-recording]
//!
//! The graph is the one process (terrain_perception) unless `--graph` names another.
//!
//! On the sample, the goal defaults to the end of the drive (`sample::sample_goal`).

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use terrain_bag::BagReader;
use terrain_core::raster::costmap_image;
use terrain_map::inflate::InflationParams;
use terrain_replay::map_eval::{map_error, path_error, Navigation};
use terrain_replay::truth_eval::label_error;
use terrain_replay::{replay, sample, Graph, ReplayOptions, OUTPUT_TOPICS};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::diagnostic_msgs::DiagnosticArray;
use terrain_ros::msgs::sensor_msgs::CameraInfo;
use terrain_ros::msgs::std_msgs::{Header, String as RosString};
use terrain_sim::truth::TruthSet;

mod evidence;
use evidence::Evidence;

const COSTMAP: &str = "/terrain_costmap/costmap";
const STEREO_ONLY: &str = "/terrain_costmap/stereo_only";
const PATH: &str = "/terrain_planner/path";

struct Args {
    out: PathBuf,
    bag: Option<PathBuf>,
    truth: Option<PathBuf>,
    model: Option<PathBuf>,
    rate: f64,
    keep: bool,
    goal: Option<(f64, f64)>,
    graph: Graph,
}

fn args() -> Result<Args> {
    let mut a = Args {
        out: "out".into(),
        bag: None,
        truth: None,
        model: None,
        rate: 1.0,
        keep: false,
        goal: None,
        graph: Graph::OneProcess,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--out" => a.out = val()?.into(),
            "--bag" => a.bag = Some(val()?.into()),
            "--truth" => a.truth = Some(val()?.into()),
            "--model" => a.model = Some(val()?.into()),
            "--rate" => a.rate = val()?.parse().context("--rate")?,
            "--keep-recording" => a.keep = true,
            "--graph" => {
                let g = val()?;
                a.graph = Graph::by_name(&g).map_err(|e| anyhow::anyhow!("--graph: {e}"))?;
            }
            "--goal" => {
                let v = val()?;
                let (x, y) = v.split_once(',').with_context(|| format!("--goal X,Y, got {v:?}"))?;
                a.goal = Some((x.trim().parse().context("--goal x")?, y.trim().parse().context("--goal y")?));
            }
            "-h" | "--help" => {
                println!("terrain_demo [--out DIR] [--bag BAG [--truth TRUTH_DIR] [--model MODEL.json]] [--rate R] [--goal X,Y] [--graph process|debian|terrain] [--keep-recording]");
                std::process::exit(0);
            }
            _ => bail!("unknown argument {k:?} (try --help)"),
        }
    }
    Ok(a)
}

/// The header stamp of a stamped message (the header is serialized first, so it decodes alone).
fn stamp_of(data: &[u8]) -> Result<terrain_bag::Time> {
    Ok(terrain_replay::stamp::bag_time(&decode::<Header>(data)?))
}

fn main() -> Result<()> {
    // The offline pass runs the stages in this process.
    terrain_core::allocator::keep_freed_buffers();
    let mut a = args()?;
    let (bag, truth_dir) = match (&a.bag, &a.truth) {
        (Some(b), t) => (b.clone(), t.clone()),
        (None, _) => {
            let (b, t) = sample::ensure_sample(|done, total| {
                if done % 20 == 0 || done == total {
                    eprintln!("simulating the sample drive: frame {done}/{total}");
                }
            })?;
            (b, Some(t))
        }
    };
    if a.goal.is_none() && a.bag.is_none() {
        a.goal = Some(sample::sample_goal());
    }
    std::fs::create_dir_all(&a.out)?;
    let work = a.out.join("ros");
    if work.exists() {
        std::fs::remove_dir_all(&work)?;
    }
    // The paper's loop: teach on one frame (strokes from the sample's truth, as a person would
    // paint them), then push the model to the running classifier.
    let model_path = match (&a.model, &truth_dir) {
        (Some(m), _) => Some(m.clone()),
        (None, Some(t)) => {
            let truth = TruthSet::open(t)?;
            let model = sample::teach_model(&bag, &truth, sample::TEACH_FRAME)?;
            let p = a.out.join("sample_model.json");
            model.save(&p)?;
            eprintln!(
                "taught a model on frame {} of the sample ({} stroked pixels): {}",
                sample::TEACH_FRAME,
                model.trained_pixels,
                p.display()
            );
            Some(p)
        }
        (None, None) => None,
    };
    // A full cloud and its labelled copy are ~20 MB a frame: recording them beside the graph
    // took ~70 % of a core from it, and the classifier labelled fewer frames than the robot
    // would. Where the stereo stage is terrain_nav's own, the clouds and images are left out of
    // the recording and made again by the offline pass: the same stages on the same bag give
    // the graph's clouds and maps to the byte (`tests/offline_matches_ros.rs`).
    let offline = a.graph != Graph::StereoImageProc;
    let topics: Vec<&str> =
        OUTPUT_TOPICS.iter().copied().filter(|t| !(offline && evidence::HEAVY_TOPICS.contains(t))).collect();
    let t0 = std::time::Instant::now();
    let opts = ReplayOptions {
        rate: a.rate,
        push_model: model_path.as_deref(),
        goal: a.goal,
        graph: a.graph,
        ..ReplayOptions::new(&bag, &work, &topics)
    };
    let recorded = replay(&opts, |s| eprintln!("replay: {s}"))?;
    let replay_s = t0.elapsed().as_secs_f64();

    // The clouds the graph made (each one recorded or judged by the monitor), its verdicts, the
    // camera's intrinsics; three evenly spaced clouds and overlays to snapshot.
    let mut cloud_stamps = std::collections::BTreeSet::new();
    let mut overlay_stamps = Vec::new();
    let mut statuses = Vec::new();
    let mut ground_status = None;
    let mut intrinsics = None;
    for m in BagReader::open(&recorded)? {
        let m = m?;
        match m.topic.as_str() {
            "/diagnostics" => {
                let d: DiagnosticArray = decode(&m.data)?;
                if d.status.iter().any(|s| s.name == terrain_nodes::stereo_monitor::DIAGNOSTIC) {
                    cloud_stamps.insert(terrain_replay::stamp::bag_time(&d.header));
                }
            }
            // Recorded only where the offline pass cannot make them again.
            evidence::POINTS => {
                cloud_stamps.insert(stamp_of(&m.data)?);
            }
            evidence::OVERLAY => overlay_stamps.push(stamp_of(&m.data)?),
            "/stereo/left/camera_info" if intrinsics.is_none() => {
                let info: CameraInfo = decode(&m.data)?;
                intrinsics = Some((info.P[0], info.P[5], info.P[2], info.P[6]));
            }
            "/stereo_monitor/status" => statuses.push(decode::<RosString>(&m.data)?.data),
            "/stereo_ground/status" => ground_status = Some(decode::<RosString>(&m.data)?.data),
            _ => {}
        }
    }
    if cloud_stamps.is_empty() {
        bail!("the graph produced no /stereo/points2 cloud that stereo_monitor saw; logs in {}", work.display());
    }
    let cloud_stamps: Vec<_> = cloud_stamps.into_iter().collect();
    let spaced = |v: &[terrain_bag::Time]| -> Vec<terrain_bag::Time> {
        if v.is_empty() {
            return vec![];
        }
        [0.25, 0.5, 0.75].iter().map(|q| v[((v.len() - 1) as f64 * q) as usize]).collect()
    };
    let picks = spaced(&cloud_stamps);
    // Offline every frame is labelled: the overlays of the picked clouds themselves.
    let overlay_picks = if offline { picks.clone() } else { spaced(&overlay_stamps) };
    let truth = truth_dir.as_deref().map(TruthSet::open).transpose()?;
    let nav = Navigation::read(&recorded, COSTMAP, STEREO_ONLY, PATH)?;
    let mut ev = Evidence::new(&a.out, picks, overlay_picks, truth.as_ref(), intrinsics);
    if offline {
        let t1 = std::time::Instant::now();
        evidence::offline_pass(&bag, model_path.as_deref(), opts.backbone, a.goal, &mut ev)?;
        eprintln!("offline pass: {:.1} s", t1.elapsed().as_secs_f64());
    } else {
        evidence::from_recording(&recorded, &mut ev)?;
    }
    let (mut written, depth, ground) = ev.finish()?;

    let frames_in =
        BagReader::open(&bag)?.filter(|m| m.as_ref().is_ok_and(|m| m.topic == "/stereo/left/image_raw")).count();
    println!("terrain_nav demo: {} replayed through the whole graph ({}: stereo, stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_planner and terrain_motor) in {replay_s:.1} s", bag.display(), a.graph.describe());
    println!("  stereo frames in bag:     {frames_in}");
    println!("  point clouds produced:    {}", cloud_stamps.len());
    let mut summary = serde_json::json!({ "bag": bag, "frames_in_bag": frames_in, "clouds": cloud_stamps.len(), "replay_s": replay_s, "status": statuses, "clouds_judged_offline": offline });
    if let Some(t) = &truth {
        if offline {
            println!("  (depth, plane and height labels: every cloud of the same stages run offline on the bag, which the replay did not record)");
        }
        let r = depth.context("no depth figures")?;
        println!("  depth vs truth (textured ground within 8 m): median error {:.2} %, p90 {:.2} %, coverage {:.0} %, gross (>10 %) {:.2} %",
            r.median_rel_error * 100.0, r.p90_rel_error * 100.0, r.coverage * 100.0, r.gross_fraction * 100.0);
        summary["depth_vs_truth"] = serde_json::to_value(&r)?;
        let g = ground.context("no ground figures")?;
        println!("  ground plane vs truth:    {} planes, normal error median {:.3} deg (max {:.3}), camera height within {:.1} mm",
            g.frames, g.median_normal_error_deg, g.max_normal_error_deg, g.max_height_error_m * 1000.0);
        println!("  height labels vs truth (within 8 m): {:.1} % of obstacle points (> 19 cm) obstacle, {:.1} % of bare ground traversable",
            g.obstacle_recall * 100.0, g.ground_traversable * 100.0);
        summary["ground_vs_truth"] = serde_json::to_value(&g)?;
        let l = label_error(&recorded, "/terrain_classifier/labels", t)?;
        println!("  terrain labels vs truth:  {} labelled frames (the classifier skips frames it cannot keep up with); ground surfaces: drivable IoU {:.3}, mud IoU {:.3}",
            l.frames, l.drivable_iou, l.mud_iou);
        summary["labels_vs_truth"] = serde_json::to_value(&l)?;
        let tm = t.map()?;
        let m = map_error(&nav, &tm, 6.0, 0.15);
        println!("  cost map vs truth (cells within 6 m of the robot, as last seen from there): {} maps;", m.maps);
        println!("    obstacles > 15 cm and mud: {:.1} % of {} seen cells lethal (obstacles {:.1} % of {}, mud {:.1} % of {}); {} cells of obstacles > 15 cm free",
            m.obstacle_lethal * 100.0, m.obstacle_seen, m.tall_lethal * 100.0, m.tall_seen, m.mud_lethal * 100.0, m.mud_seen, m.tall_free);
        println!("    tall grass: stereo alone lethal in {:.1} %; fused not lethal in {:.1} %, passable after inflation in {:.1} % of {} cells; mud: stereo alone free in {:.1} %, fused lethal in {:.1} %",
            m.tall_grass_stereo_only_lethal * 100.0, m.tall_grass_not_lethal * 100.0, m.tall_grass_passable * 100.0, m.tall_grass_seen, m.mud_stereo_only_free * 100.0, m.mud_lethal * 100.0);
        summary["map_vs_truth"] = serde_json::to_value(&m)?;
        if let Some(goal) = a.goal {
            let p = path_error(&nav, &tm, goal, &InflationParams::default(), 0.15);
            println!("  planner: {} of {} paths planned, {} reach the goal ({:.2} m from it at the end); {} points on impassable cells, {} on obstacles > 15 cm",
                p.planned, p.paths, p.reaching_goal, p.final_distance_to_goal_m, p.points_on_impassable, p.points_on_tall_obstacles);
            summary["paths_vs_truth"] = serde_json::to_value(&p)?;
        }
    }
    // The cost maps people look at: halfway and at the end, with the path planned on each.
    let paths: std::collections::HashMap<terrain_bag::Time, &Vec<(f64, f64)>> =
        nav.paths.iter().map(|(t, p)| (*t, p)).collect();
    let (fused, stereo) = (&nav.fused, &nav.stereo_only);
    for (name, list) in [("costmap", fused), ("stereo_only_map", stereo)] {
        for (tag, q) in [("half", 0.5), ("end", 1.0)] {
            if let Some(map) = list.get(((list.len().max(1) - 1) as f64 * q) as usize) {
                let path = if name == "costmap" {
                    paths.get(&map.stamp).map(|p| p.to_vec()).unwrap_or_default()
                } else {
                    vec![]
                };
                let p = a.out.join(format!("{name}_{tag}.png"));
                terrain_core::atomic::save_png_atomic(&costmap_image(&map.grid, &path, a.goal, 2), &p)?;
                written.push(p);
            }
        }
    }
    if let Some(last) = statuses.last() {
        println!("  stereo_monitor status:    {last}");
    }
    if let Some(last) = &ground_status {
        println!("  stereo_ground status:     {last}");
    }
    let summary_path = a.out.join("summary.json");
    terrain_core::atomic::write_atomic(&summary_path, serde_json::to_string_pretty(&summary)?.as_bytes())?;
    println!("  wrote {} and:", summary_path.display());
    for p in &written {
        println!("    {}", p.display());
    }
    if a.keep {
        println!("  recording kept: {}", recorded.display());
    } else {
        std::fs::remove_file(&recorded)?;
    }
    Ok(())
}

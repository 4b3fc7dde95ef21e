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
use terrain_map::inflate::InflationParams;
use terrain_replay::eval::{depth_error, ground_error, label_error};
use terrain_replay::map_eval::{map_error, path_error, Navigation};
use terrain_replay::snapshots::{costmap_image, depth_image, label_overlay, rgb_from_msg, save_colormap};
use terrain_replay::{replay, sample, Graph, ReplayOptions, OUTPUT_TOPICS};
use terrain_ros::convert::decode;
use terrain_ros::msgs::sensor_msgs::{CameraInfo, Image, PointCloud2};
use terrain_ros::msgs::std_msgs::{Header, String as RosString};
use terrain_sim::scene::Class;
use terrain_sim::truth::TruthSet;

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
    let t0 = std::time::Instant::now();
    let recorded = replay(
        &ReplayOptions {
            rate: a.rate,
            push_model: model_path.as_deref(),
            goal: a.goal,
            graph: a.graph,
            ..ReplayOptions::new(&bag, &work, OUTPUT_TOPICS)
        },
        |s| eprintln!("replay: {s}"),
    )?;
    let replay_s = t0.elapsed().as_secs_f64();

    // Pick three evenly spaced clouds for snapshots and gather the monitor's verdicts.
    let mut cloud_stamps = Vec::new();
    let mut overlay_stamps = Vec::new();
    let mut statuses = Vec::new();
    let mut ground_status = None;
    for m in BagReader::open(&recorded)? {
        let m = m?;
        match m.topic.as_str() {
            "/stereo/points2" => cloud_stamps.push(stamp_of(&m.data)?),
            "/terrain_classifier/overlay" => overlay_stamps.push(stamp_of(&m.data)?),
            "/stereo_monitor/status" => statuses.push(decode::<RosString>(&m.data)?.data),
            "/stereo_ground/status" => ground_status = Some(decode::<RosString>(&m.data)?.data),
            _ => {}
        }
    }
    if cloud_stamps.is_empty() {
        bail!("the graph produced no /stereo/points2 cloud; logs in {}", work.display());
    }
    let picks: Vec<_> =
        [0.25, 0.5, 0.75].iter().map(|q| cloud_stamps[((cloud_stamps.len() - 1) as f64 * q) as usize]).collect();
    let overlay_picks: Vec<_> = if overlay_stamps.is_empty() {
        vec![]
    } else {
        [0.25, 0.5, 0.75].iter().map(|q| overlay_stamps[((overlay_stamps.len() - 1) as f64 * q) as usize]).collect()
    };
    let truth = truth_dir.as_deref().map(TruthSet::open).transpose()?;
    let nav = Navigation::read(&recorded, COSTMAP, STEREO_ONLY, PATH)?;
    let mut written = Vec::new();
    let mut intrinsics = None;
    let mut left_images: Vec<Option<image::RgbImage>> = vec![None; picks.len()];
    let mut labelled: Vec<Option<PointCloud2>> = vec![None; picks.len()];
    for m in BagReader::open(&recorded)? {
        let m = m?;
        if m.topic == "/stereo/left/camera_info" && intrinsics.is_none() {
            let info: CameraInfo = decode(&m.data)?;
            intrinsics = Some((info.P[0], info.P[5], info.P[2], info.P[6]));
        }
        if m.topic == "/terrain_classifier/overlay" {
            if let Some(k) = overlay_picks.iter().position(|&t| t == stamp_of(&m.data).unwrap_or_default()) {
                let p = a.out.join(format!("terrain_labels_{k}.png"));
                terrain_core::atomic::save_png_atomic(&rgb_from_msg(&decode::<Image>(&m.data)?)?, &p)?;
                written.push(p);
            }
            continue;
        }
        if !m.topic.starts_with("/stereo") {
            continue;
        }
        let Some(k) = picks.iter().position(|&t| t == stamp_of(&m.data).unwrap_or_default()) else { continue };
        match m.topic.as_str() {
            "/stereo/left/image_rect_color" => {
                let p = a.out.join(format!("left_rect_{k}.png"));
                let img = rgb_from_msg(&decode::<Image>(&m.data)?)?;
                terrain_core::atomic::save_png_atomic(&img, &p)?;
                written.push(p);
                left_images[k] = Some(img);
            }
            "/stereo_ground/labelled_cloud" => labelled[k] = Some(decode(&m.data)?),
            "/stereo/points2" => {
                let msg: PointCloud2 = decode(&m.data)?;
                let (w, h, depth) = depth_image(&msg)?;
                let p = a.out.join(format!("stereo_depth_{k}.png"));
                save_colormap(&p, w, h, &depth, 0.0, 15.0)?;
                written.push(p);
                if let Some(t) = &truth {
                    if let Some(f) = t.frame_at(terrain_replay::stamp::bag_time(&msg.header)) {
                        let td = t.depth_m(f)?;
                        let err: Vec<f32> = depth
                            .iter()
                            .zip(&td)
                            .map(|(&s, &d)| if d > 0.0 && s.is_finite() { (s - d).abs() / d } else { f32::NAN })
                            .collect();
                        let p = a.out.join(format!("depth_error_{k}.png"));
                        save_colormap(&p, w, h, &err, 0.0, 0.05)?;
                        written.push(p);
                    }
                }
            }
            _ => {}
        }
    }

    for k in 0..picks.len() {
        if let (Some(img), Some(cloud), Some(intr)) = (&left_images[k], &labelled[k], intrinsics) {
            let p = a.out.join(format!("stereo_labels_{k}.png"));
            terrain_core::atomic::save_png_atomic(&label_overlay(img, cloud, intr)?, &p)?;
            written.push(p);
        }
    }
    let frames_in =
        BagReader::open(&bag)?.filter(|m| m.as_ref().is_ok_and(|m| m.topic == "/stereo/left/image_raw")).count();
    println!("terrain_nav demo: {} replayed through the whole graph ({}: stereo, stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_planner and terrain_motor) in {replay_s:.1} s", bag.display(), a.graph.describe());
    println!("  stereo frames in bag:     {frames_in}");
    println!("  point clouds produced:    {}", cloud_stamps.len());
    let mut summary = serde_json::json!({ "bag": bag, "frames_in_bag": frames_in, "clouds": cloud_stamps.len(), "replay_s": replay_s, "status": statuses });
    if let Some(t) = &truth {
        let ground = [Class::Gravel as u8, Class::ShortGrass as u8, Class::Mud as u8];
        let r = depth_error(&recorded, "/stereo/points2", t, &ground, 8.0)?;
        println!("  depth vs truth (textured ground within 8 m): median error {:.2} %, p90 {:.2} %, coverage {:.0} %, gross (>10 %) {:.2} %",
            r.median_rel_error * 100.0, r.p90_rel_error * 100.0, r.coverage * 100.0, r.gross_fraction * 100.0);
        summary["depth_vs_truth"] = serde_json::to_value(&r)?;
        let g = ground_error(&recorded, "/stereo_ground/ground_plane", "/stereo_ground/labelled_cloud", t, 0.19, 8.0)?;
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
                terrain_core::atomic::save_png_atomic(&costmap_image(map, &path, a.goal, 2), &p)?;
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

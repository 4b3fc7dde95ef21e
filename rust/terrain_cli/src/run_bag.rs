//! `terrain_nav run --bag X.bag --out DIR`: the whole graph in one process without a roscore
//! (`terrain_nodes::pipeline` on an in-memory bus), fed from a bag as fast as the CPU allows.
//! Every frame is finished before the next message is read, so every stereo frame is labelled
//! and the maps depend on the bag alone. Writes the last cost map with the last path and the
//! goal (`costmap.png`, drawn as `terrain_demo` draws its maps), the classifier's last overlay (`overlay.png`), the last path (`path.csv`)
//! and what each stage made (`summary.json`).

use crate::progress::Progress;
use anyhow::{Context, Result};
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use terrain_core::atomic::{save_png_atomic, write_atomic};
use terrain_core::raster::costmap_image;
use terrain_nodes::offline::{self, OfflineOptions};
use terrain_nodes::pipeline::PipelineParams;
use terrain_ros::bus::Level;
use terrain_ros::msg_convert::cost_grid_from_msg;
use terrain_ros::msg_convert::rgb_from_image;
use terrain_ros::msgs::nav_msgs::{OccupancyGrid, Path};
use terrain_ros::msgs::sensor_msgs::Image;
use terrain_ros::msgs::std_msgs::String as RosString;
use terrain_ros::params::ParamValue;
use terrain_ros::MemoryBus;

#[derive(Args)]
pub struct RunArgs {
    /// The bag: the stereo pair's image_raw and camera_info under --camera, /tf, /odom.
    #[arg(long)]
    bag: PathBuf,
    /// Where the cost map, overlay, path and summary go.
    #[arg(long)]
    out: PathBuf,
    /// Terrain model to classify with (`terrain_nav train`, the teaching page); without one the
    /// classifier waits and the maps are stereo's alone.
    #[arg(long)]
    model: Option<PathBuf>,
    /// The classifier's backbone; the model must be trained on the same.
    #[arg(long, default_value = "efficientnet-lite0")]
    backbone: String,
    /// Goal in the odom frame, "X,Y" [m]: the planner plans towards it.
    #[arg(long)]
    goal: Option<String>,
    /// Namespace of the camera's topics in the bag.
    #[arg(long, default_value = "/stereo")]
    camera: String,
    /// Only the first this many seconds of the bag [s].
    #[arg(long)]
    seconds: Option<f64>,
    /// The stages' parameters, as `rosparam load FILE /terrain_perception` takes them: a map per
    /// stage (`stereo_ground: {obstacle_height_m: 0.1}`, `terrain_costmap: {size_m: 20}`).
    /// `--model` and `--backbone` are applied over it.
    #[arg(long)]
    params: Option<PathBuf>,
}

/// A rosparam YAML file as `<stage>/<name>` values (nested maps joined by `/`).
pub fn params_from_yaml(text: &str, origin: &str) -> Result<BTreeMap<String, ParamValue>> {
    use yaml_rust::Yaml;
    let docs = yaml_rust::YamlLoader::load_from_str(text).with_context(|| format!("{origin}: not YAML"))?;
    let mut out = BTreeMap::new();
    fn walk(prefix: &str, y: &Yaml, out: &mut BTreeMap<String, ParamValue>, origin: &str) -> Result<()> {
        let value = match y {
            Yaml::Hash(h) => {
                for (k, v) in h {
                    let key = match k {
                        Yaml::String(s) => s.clone(),
                        other => anyhow::bail!("{origin}: a key under {prefix:?} is not a name: {other:?}"),
                    };
                    let path = if prefix.is_empty() { key } else { format!("{prefix}/{key}") };
                    walk(&path, v, out, origin)?;
                }
                return Ok(());
            }
            Yaml::Real(r) => ParamValue::Float(r.parse().with_context(|| format!("{origin}: {prefix} = {r}"))?),
            Yaml::Integer(i) => ParamValue::Int(*i),
            Yaml::Boolean(b) => ParamValue::Bool(*b),
            Yaml::String(s) => ParamValue::Str(s.clone()),
            Yaml::Null => return Ok(()),
            other => anyhow::bail!("{origin}: {prefix} is not a number, bool or string: {other:?}"),
        };
        out.insert(prefix.trim_start_matches('/').to_string(), value);
        Ok(())
    }
    for d in &docs {
        walk("", d, &mut out, origin)?;
    }
    Ok(out)
}

/// Every stage's parameters: the file's, then `classifier` over them; a name no stage reads is
/// an error (a typo must not be a silent default).
fn pipeline_params(file: Option<&PathBuf>, classifier: &[(&str, ParamValue)]) -> Result<PipelineParams> {
    let mut set: std::collections::HashMap<String, ParamValue> = match file {
        Some(f) => {
            let text = std::fs::read_to_string(f).with_context(|| f.display().to_string())?;
            params_from_yaml(&text, &f.display().to_string())?.into_iter().collect()
        }
        None => Default::default(),
    };
    for (k, v) in classifier {
        set.insert(format!("terrain_classifier/{k}"), v.clone());
    }
    let read = PipelineParams::read(&set);
    let unknown: Vec<&String> = set.keys().filter(|k| !read.known.contains(k)).collect();
    if !unknown.is_empty() {
        anyhow::bail!(
            "no stage reads {unknown:?} (a stage's parameters are `<stage>: {{name: value}}`, stages {:?})",
            terrain_nodes::pipeline::stages()
        );
    }
    let params = read.params.map_err(|e| anyhow::anyhow!("invalid parameters: {}", e.join("; ")))?;
    for line in &read.echo {
        if line.contains("(set)") {
            eprintln!("{line}");
        }
    }
    Ok(params)
}

/// The stages' outputs counted, and the last of those that are written out.
struct Outputs {
    /// The camera's cloud topic.
    points: String,
    counts: BTreeMap<String, usize>,
    costmap: Option<OccupancyGrid>,
    path: Option<Path>,
    overlay: Option<Image>,
}

const COSTMAP: &str = "/terrain_costmap/costmap";
const PATH: &str = "/terrain_planner/path";
const OVERLAY: &str = "/terrain_classifier/overlay";

impl Outputs {
    fn new(camera: &str) -> Outputs {
        let points = format!("{camera}/points2");
        Outputs { points, counts: BTreeMap::new(), costmap: None, path: None, overlay: None }
    }

    fn take(&mut self, bus: &MemoryBus) {
        let mut count = |topic: &str, n: usize| *self.counts.entry(topic.to_string()).or_default() += n;
        let maps = bus.drain_published::<OccupancyGrid>(COSTMAP);
        count(COSTMAP, maps.len());
        let paths = bus.drain_published::<Path>(PATH);
        count(PATH, paths.len());
        let overlays = bus.drain_published::<Image>(OVERLAY);
        count(OVERLAY, overlays.len());
        // Clouds, label images and commands are counted, not copied out.
        for topic in [self.points.as_str(), "/stereo_ground/labelled_cloud", "/terrain_classifier/labels", "/cmd_vel"] {
            count(topic, bus.published_count(topic));
        }
        self.costmap = maps.into_iter().last().or(self.costmap.take());
        self.path = paths.into_iter().last().or(self.path.take());
        self.overlay = overlays.into_iter().last().or(self.overlay.take());
    }
}

pub fn run(a: RunArgs) -> Result<()> {
    let mut classifier = vec![("backbone", ParamValue::Str(a.backbone.clone()))];
    if let Some(m) = &a.model {
        classifier.push(("model_path", ParamValue::Str(m.display().to_string())));
    }
    let params = pipeline_params(a.params.as_ref(), &classifier)?;
    let goal = match &a.goal {
        None => None,
        Some(g) => Some(
            g.split_once(',')
                .and_then(|(x, y)| Some((x.trim().parse().ok()?, y.trim().parse().ok()?)))
                .with_context(|| format!("--goal {g:?}: expected X,Y in metres, e.g. 10.5,-0.7"))?,
        ),
    };
    std::fs::create_dir_all(&a.out).with_context(|| a.out.display().to_string())?;
    let bar = Progress::spinner("the whole graph over the bag");
    let mut outputs = Outputs::new(&a.camera);
    // Every warning and error, by its text: logged lines and the stages' WARN/ERROR statuses.
    let mut warnings: BTreeMap<String, (usize, f64)> = BTreeMap::new();
    let status_topics: Vec<String> =
        terrain_nodes::node_table::rows().iter().map(|r| format!("{}/status", r.global_name(&a.camera))).collect();
    let t_wall = std::time::Instant::now();
    let opts = OfflineOptions { bag: &a.bag, camera: &a.camera, goal, seconds: a.seconds };
    let report = offline::run_bag(&opts, params, |bus, t| {
        outputs.take(bus);
        let mut note = |text: String| {
            let e = warnings.entry(text.clone()).or_insert((0, t));
            if e.0 == 0 {
                bar.println(text);
            }
            e.0 += 1;
        };
        for (level, text) in bus.drain_logs().into_iter().filter(|(l, _)| *l != Level::Info) {
            note(format!("{level:?}: {text}"));
        }
        for topic in &status_topics {
            for s in bus.drain_published::<RosString>(topic) {
                if s.data.starts_with("WARN") || s.data.starts_with("ERROR") {
                    note(format!("{}: {}", topic.trim_end_matches("/status").trim_start_matches('/'), s.data));
                }
            }
        }
        let maps = outputs.counts.get(COSTMAP).copied().unwrap_or(0);
        bar.tick(format!("{t:.1} s of the bag, {maps} cost maps"));
    })
    .map_err(anyhow::Error::msg)?;
    bar.finish();
    let wall_s = t_wall.elapsed().as_secs_f64();
    let last_t = report.bag_seconds;
    if let Some(map) = &outputs.costmap {
        let path: Vec<(f64, f64)> =
            outputs.path.iter().flat_map(|p| &p.poses).map(|p| (p.pose.position.x, p.pose.position.y)).collect();
        let grid = cost_grid_from_msg(map).map_err(|e| anyhow::anyhow!("the last cost map: {e}"))?;
        save_png_atomic(&costmap_image(&grid, &path, goal, 2), &a.out.join("costmap.png"))?;
    }
    if let Some(img) = &outputs.overlay {
        let (w, h, rgb) = rgb_from_image(img)?;
        let img = image::RgbImage::from_raw(w as u32, h as u32, rgb).context("overlay size")?;
        save_png_atomic(&img, &a.out.join("overlay.png"))?;
    }
    if let Some(path) = &outputs.path {
        let csv: String = std::iter::once("x_m,y_m\n".to_string())
            .chain(path.poses.iter().map(|p| format!("{:.3},{:.3}\n", p.pose.position.x, p.pose.position.y)))
            .collect();
        write_atomic(&a.out.join("path.csv"), csv.as_bytes())?;
    }
    let summary = serde_json::json!({
        "bag": a.bag.display().to_string(),
        "bag_seconds": last_t,
        "wall_seconds": wall_s,
        "messages": report.messages,
        "skipped_types": report.skipped,
        "published": outputs.counts,
        "warnings": warnings.values().map(|(n, _)| n).sum::<usize>(),
        "warning_texts": warnings
            .iter()
            .map(|(text, (n, t))| serde_json::json!({"text": text, "count": n, "first_bag_s": t}))
            .collect::<Vec<_>>(),
    });
    write_atomic(&a.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    println!(
        "{last_t:.1} s of the bag in {wall_s:.1} s: {} clouds, {} labelled clouds, {} classified frames, {} cost maps, {} paths -> {}",
        outputs.counts.get(&outputs.points).unwrap_or(&0),
        outputs.counts.get("/stereo_ground/labelled_cloud").unwrap_or(&0),
        outputs.counts.get("/terrain_classifier/labels").unwrap_or(&0),
        outputs.counts.get(COSTMAP).unwrap_or(&0),
        outputs.counts.get(PATH).unwrap_or(&0),
        a.out.display()
    );
    if !warnings.is_empty() {
        println!("{} kinds of warning or error (summary.json has them all):", warnings.len());
        for (text, (n, t)) in &warnings {
            println!("  {n} x from {t:.1} s: {text}");
        }
    }
    Ok(())
}

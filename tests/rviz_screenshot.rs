//! `rviz/terrain_nav.rviz` opens under Xvfb on a real graph replaying the sample bag, and its 3D
//! view shows the stereo height labels (green traversable, red obstacle) and the cost map
//! (rviz's costmap palette: lethal magenta, inscribed cyan). The screenshot is kept as a test
//! artefact: `target/tmp/rviz_replay.png`.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;
use terrain_replay::{sample, RosGraph};

/// Xvfb on a display number it picks itself (`-displayfd`), killed when dropped.
struct Xvfb(std::process::Child, String);

impl Xvfb {
    fn start() -> Xvfb {
        let mut child = Command::new("Xvfb")
            .args(["-displayfd", "1", "-screen", "0", "1400x900x24", "-nolisten", "tcp"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb (scripts/setup.sh installs xvfb)");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        Xvfb(child, format!(":{}", line.trim()))
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn rviz_shows_the_height_labels_and_the_cost_map() {
    let (bag, _) = sample::ensure_sample(|_, _| {}).unwrap();
    let x = Xvfb::start();
    let work = std::env::temp_dir().join(format!("terrain_nav_rviz_{}", std::process::id()));
    std::fs::create_dir_all(&work).unwrap();
    let mut g = RosGraph::start(&work).unwrap();
    std::env::set_var("DISPLAY", &x.1); // inherited by roslaunch's rviz
                                        // As a user starts it: the sample's taught model and goal from the launch file's defaults.
    g.launch("terrain_nav", "replay.launch", &[("play", "false"), ("rviz", "true")]).unwrap();
    g.wait_for_subscriber("/stereo_ground/labelled_cloud", "/rviz", Duration::from_secs(60)).unwrap();
    g.wait_for_subscriber("/terrain_costmap/costmap", "/rviz", Duration::from_secs(60)).unwrap();
    g.spawn("play", "rosbag", &["play", "--clock", "--quiet", bag.to_str().unwrap()]).unwrap();
    // rviz on a loaded machine may take a while to draw: look every 2 s until both show (or
    // the drive is long over), keeping the last screenshot.
    let shot = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rviz_replay.png");
    let start = std::time::Instant::now();
    let counts = loop {
        std::thread::sleep(Duration::from_secs(2));
        let ok = Command::new("import")
            .args(["-display", &x.1, "-window", "root", shot.to_str().unwrap()])
            .status()
            .unwrap();
        assert!(ok.success(), "screenshot failed");
        let c = colours(&image::open(&shot).unwrap().to_rgb8());
        let (green, red, magenta, cyan) = c;
        if (green > 20_000 && red > 2_000 && magenta > 2_000 && cyan > 500) || start.elapsed() > Duration::from_secs(60)
        {
            break c;
        }
    };
    // The launch file's goal and model reached the planner and the classifier.
    let planner =
        g.wait_for_message("/terrain_planner/status", Duration::from_secs(30), |s| s.contains("path")).unwrap();
    let info =
        g.wait_for_message("/terrain_classifier/model_info", Duration::from_secs(30), |s| s.contains("model")).unwrap();
    let launch_log = g.log_of("roslaunch_replay.launch");
    drop(g);
    let rviz_lines: Vec<&str> = launch_log.lines().filter(|l| l.contains("rviz")).collect();
    let died = rviz_lines.iter().filter(|l| l.contains("process has died")).count();
    eprintln!("rviz died {died} times while starting (replay.launch respawns it)");
    let why = format!("rviz died {died} times; its lines in the launch output:\n{}", rviz_lines.join("\n"));
    assert!(planner.contains("goal (10.5, -0.7)"), "{planner}");
    assert!(info.contains("backbone efficientnet-lite0"), "{info}");
    let (green, red, magenta, cyan) = counts;
    eprintln!("rviz screenshot {}: {green} green and {red} red label pixels; cost map {magenta} lethal, {cyan} inscribed pixels", shot.display());
    assert!(green > 20_000 && red > 2_000, "{green} green, {red} red pixels in {}; {why}", shot.display());
    assert!(
        magenta > 2_000 && cyan > 500,
        "cost map: {magenta} lethal and {cyan} inscribed pixels in {}; {why}",
        shot.display()
    );
    std::fs::remove_dir_all(&work).ok();
}

/// Pixels of the labelled cloud's colours (rviz's Intensity transformer from (0,200,0) to
/// (230,0,0)) and of the cost map's lethal and inscribed colours at 70 % over the background:
/// (green, red, magenta, cyan).
fn colours(img: &image::RgbImage) -> (usize, usize, usize, usize) {
    let (mut green, mut red, mut magenta, mut cyan) = (0, 0, 0, 0);
    for p in img.pixels() {
        let [r, gr, b] = p.0;
        green += (gr > 150 && r < 80 && b < 80) as usize;
        red += (r > 170 && gr < 80 && b < 80) as usize;
        magenta += (r > 150 && gr < 70 && b > 150) as usize;
        cyan += (r < 70 && gr > 150 && b > 150) as usize;
    }
    (green, red, magenta, cyan)
}

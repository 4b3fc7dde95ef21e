//! No message can stop a node (#17). The whole graph runs on a real master (replay.launch with
//! the sample's model and goal); `tests/fuzz/tcpros_fuzz.py` asks the master which topics the
//! nodes subscribe to, registers its own publishers and writes malformed messages straight
//! onto the TCPROS connections, family by family (hostile field values, lying length
//! prefixes and flipped bytes, truncated bodies, lying and oversized frames). After each
//! family every node is still running and its memory has not grown beyond the stated bound;
//! after the last the graph still maps a stretch of the sample bag end to end: labelled clouds,
//! classifier labels, cost maps, paths and motor commands all come out. One stretch at the
//! end, not one per family: a family that wedges a node still shows there, what one family
//! leaves behind meets the next (how a stray `/tf` edge was found that a stretch between
//! families had hidden), and each stretch cost ~25 s. Two graphs: the nodes behind
//! Debian's stereo_image_proc, and the one process (`one_process:=true`) on every input it takes
//! from ROS: the raw pair and camera_infos its terrain_stereo stage takes (the terrain_stereo
//! node's logic), `/tf`, `/odom`, goals and model pushes; one at a time, as each fills the machine.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;
use terrain_bag::BagReader;
use terrain_replay::ros_graph::RosGraph;
use terrain_replay::{graph_inputs, sample, Graph, ONE_PROCESS_NODE};
use terrain_ros::msg_convert::decode;
use terrain_ros::msgs::nav_msgs::OccupancyGrid;
use terrain_tests::Sample;

/// One graph on the machine at a time.
static ONE_GRAPH: Mutex<()> = Mutex::new(());

/// A fuzzed graph: which stereo stage, whose inputs are fuzzed (each must survive), what the
/// fuzzer must reach, and how many messages a topic gets per family.
struct Campaign {
    name: &'static str,
    graph: Graph,
    nodes: &'static [&'static str],
    reached: &'static [&'static str],
    count: &'static str,
    /// Messages and frames sent over all families, at least.
    min_total: usize,
    /// What the nodes must have logged about the malformed input.
    said: &'static [&'static str],
}

/// terrain_nav's nodes behind the stereo stage, on every input they take.
const NODES_BEHIND_STEREO: Campaign = Campaign {
    name: "fuzz",
    graph: Graph::StereoImageProc,
    nodes: &[
        "terrain_classifier",
        "terrain_costmap",
        "terrain_planner",
        "terrain_motor",
        "stereo_ground",
        "stereo_monitor",
    ],
    reached: &[
        "/stereo/points2",
        "/stereo/left/image_rect_color",
        "/stereo_ground/labelled_cloud",
        "/stereo_ground/ground_plane",
        "/stereo/left/camera_info",
        "/tf",
        "/terrain_costmap/costmap",
        "/move_base_simple/goal",
        "/terrain_planner/path",
        "/odom",
        "/terrain_classifier/model",
    ],
    count: "300",
    min_total: 10_000,
    said: &["dropped a malformed", "refused a frame of 33554432 bytes", "an array claims"],
};

/// The one process, on everything it takes from ROS (its stages pass the rest by reference).
const ONE_PROCESS: Campaign = Campaign {
    name: "fuzz_one_process",
    graph: Graph::OneProcess,
    nodes: &["terrain_perception"],
    reached: &[
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
        "/stereo/left/camera_info",
        "/stereo/right/camera_info",
        "/tf",
        "/odom",
        "/move_base_simple/goal",
        "/terrain_classifier/model",
    ],
    count: "100",
    min_total: 3_000,
    said: &["dropped a malformed", "refused a frame of 33554432 bytes"],
};
/// Each node's `~max_message_bytes` here [bytes]: above the sample's clouds (9.8 MB), below the
/// fuzzer's oversized frame (32 MiB), so the refusal path runs.
const MAX_MESSAGE_BYTES: &str = "16777216";
/// Outputs of every stage, counted in each stretch of the bag.
const OUTPUTS: &[&str] = &[
    "/stereo/points2",
    "/stereo_ground/labelled_cloud",
    "/terrain_classifier/labels",
    "/terrain_costmap/costmap",
    "/terrain_costmap/stereo_only",
    "/terrain_planner/path",
    "/terrain_motor/cmd_vel",
];
/// Memory bound: a node's resident set after a family may exceed the one it had after the first
/// stretch of the bag by at most this factor plus [`RSS_SLACK_KB`].
const RSS_FACTOR: f64 = 1.5;
const RSS_SLACK_KB: u64 = 64 * 1024;

/// A node's full name in graph.launch.
fn node_path(node: &str) -> String {
    if node == "terrain_perception" {
        ONE_PROCESS_NODE.to_string()
    } else {
        format!("/{node}")
    }
}

fn rss_kb(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.split_whitespace().next()?.parse().ok())
}

/// pid of each of `nodes`, found by its `__name:=` among the processes of this graph.
fn node_pids(graph: &RosGraph, nodes: &[&'static str]) -> BTreeMap<&'static str, i32> {
    let procs = graph.survivors();
    nodes
        .iter()
        .filter_map(|&n| {
            procs
                .iter()
                .find(|(_, cmd)| cmd.split_whitespace().any(|a| a == format!("__name:={n}")))
                .map(|(pid, _)| (n, *pid))
        })
        .collect()
}

fn send_goal(graph: &mut RosGraph, n: usize) {
    let (x, y) = sample::sample_goal();
    let msg =
        format!("{{header: {{frame_id: odom}}, pose: {{position: {{x: {x}, y: {y}}}, orientation: {{w: 1.0}}}}}}");
    // A new latched publisher each time: the planner connects to it and gets the goal back,
    // whatever goal a family left it with.
    graph
        .spawn(
            &format!("goal_{n}"),
            "rostopic",
            &["pub", "-l", "/move_base_simple/goal", "geometry_msgs/PoseStamped", &msg],
        )
        .unwrap();
    if let Err(e) =
        graph.wait_for_message("/terrain_planner/goal", Duration::from_secs(30), |m| m.contains(&format!("x: {x}")))
    {
        hold_for_a_look(graph);
        panic!("the planner did not take the goal: {e:#}");
    }
}

/// With TERRAIN_NAV_FUZZ_HOLD set, a failing graph is kept running for 10 minutes, to attach a
/// debugger to the node that stopped.
fn hold_for_a_look(graph: &RosGraph) {
    if std::env::var_os("TERRAIN_NAV_FUZZ_HOLD").is_some() {
        eprintln!("holding the graph (master {}) for 10 minutes: {:?}", graph.master_uri(), graph.survivors());
        std::thread::sleep(Duration::from_secs(600));
    }
}

/// The bag's rate in every stretch: slow enough that the classifier labels every frame on 2
/// cores (as `replay_determinism`'s 0.4), so the stretch with nonsense in it can be compared
/// map by map with the one without.
const STRETCH_RATE: f64 = 0.4;
/// Seconds of the bag in a stretch.
const STRETCH_S: f64 = 4.0;

/// Plays the bag's first seconds and counts what each stage published; the recording's path.
fn map_a_stretch(graph: &mut RosGraph, bag: &Path, work: &Path, n: usize) -> (BTreeMap<String, usize>, PathBuf) {
    send_goal(graph, n);
    let recorded = work.join(format!("stretch_{n}.bag"));
    let recorder = graph.record(OUTPUTS, &recorded).unwrap();
    graph.play(bag, STRETCH_RATE, Some(STRETCH_S), Duration::from_secs(120)).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let out = recorder.stop().unwrap();
    let mut counts: BTreeMap<String, usize> = OUTPUTS.iter().map(|t| (t.to_string(), 0)).collect();
    for m in BagReader::open(&out).unwrap() {
        *counts.entry(m.unwrap().topic.clone()).or_default() += 1;
    }
    (counts, out)
}

/// Lethal cells of each map of `topic` in a recording, by stamp [ns].
fn lethal_by_stamp(recorded: &Path, topic: &str) -> BTreeMap<i64, usize> {
    BagReader::open(recorded)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == topic)
        .map(|m| {
            let g: OccupancyGrid = decode(&m.data).unwrap();
            (g.header.stamp.nanos(), g.data.iter().filter(|&&c| c == 100).count())
        })
        .collect()
}

/// Starts `tests/fuzz/sense_inputs.py` (one phase) as `name`.
fn start_sense_inputs(graph: &mut RosGraph, campaign: &Campaign, phase: &str, model: &Path, name: &str) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/sense_inputs.py");
    let g = if campaign.graph == Graph::OneProcess { "one_process" } else { "separate" };
    // Its rows spread over the stretch's wall-clock length, less a second.
    let seconds = (STRETCH_S / STRETCH_RATE - 1.0).to_string();
    let model = model.display().to_string();
    let args = [script.to_str().unwrap(), "--graph", g, "--phase", phase, "--seconds", &seconds, "--model", &model];
    graph.spawn(name, "/usr/bin/python3", &args).unwrap();
}

/// Waits for the script started as `name` to end; what it sent, by kind.
fn sense_inputs_sent(graph: &mut RosGraph, name: &str) -> serde_json::Value {
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    let status = loop {
        match graph.finished(name) {
            Some(s) => break Some(s),
            None if std::time::Instant::now() > deadline => break None,
            None => std::thread::sleep(Duration::from_millis(200)),
        }
    };
    let out = graph.log_of(name);
    assert!(status.is_some_and(|s| s.success()), "sense_inputs.py ({name}) failed or hung: {out}");
    serde_json::from_str(out.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// Lethal cells the fused maps of two plays of one stretch may differ by [cells]: 5 % of the
/// 300x300 map, under half of the smallest effect #39 measured (stray camera_infos: +11,879; a
/// model with a cost of 255: +16,150). Frames the classifier skips under the load of the
/// nonsense (a model push to parse) move the fused maps by what those frames alone saw: seen
/// 8–668 cells. The stereo-only maps, which no classifier timing touches, must agree exactly.
const REPLAY_NOISE_CELLS: usize = 4500;
/// And the stereo-only maps, which no classifier timing touches [cells].
const STEREO_NOISE_CELLS: usize = 0;

/// What the nodes must log of #39's rows, whichever graph.
const SENSE_SAID: &[&str] = &[
    "a camera_info disagrees with the model in use",
    "camera_info refused: camera_info makes no sense: K[0] = NaN",
    "no plausible baseline",
    "K[4] = NaN",
    "P[5] = inf",
    "P[2] = NaN",
    "odometry rejected: a twist that is not a number",
    "odometry rejected: stamped 0",
    "odometry rejected: stamped 1.000 s",
    "ahead of the clock",
    "stamped 0: no time",
    "has cost 255: costs run from 0 (free) to 100",
    "appears twice in the class table",
    "time jumps only with the clock",
];
/// And the one process's stereo, of a pair of two sizes (behind Debian's stereo_image_proc such
/// a pair is its to refuse: the camera_infos go straight to terrain_nav's nodes there, the
/// images not at all).
const SENSE_SAID_OF_CAMERAS: &[&str] = &["left camera_info is 640x480, the right 480x640"];

/// #39's rows, well-formed and senseless, sent while the bag plays: each is refused with its
/// reason in the log, and no cost map of the stretch differs from the same stretch played just
/// before without them (the bag played again, as this one is). Then a flood of lone left
/// images, counted on /diagnostics.
fn senseless_inputs_change_no_map(graph: &mut RosGraph, campaign: &Campaign, bag: &Path, work: &Path, model: &Path) {
    let (_, clean) = map_a_stretch(graph, bag, work, 2);
    start_sense_inputs(graph, campaign, "stretch", model, "sense_stretch");
    // Its publishers connect while nothing plays (3 s); its rows wait for the bag's clock.
    std::thread::sleep(Duration::from_secs(4));
    let (_, dirty) = map_a_stretch(graph, bag, work, 3);
    let sent = sense_inputs_sent(graph, "sense_stretch");
    eprintln!("senseless inputs sent: {sent}");
    assert_eq!(sent["stray_camera_info_fx_100"], 100, "{sent}");
    for (topic, noise) in
        [("/terrain_costmap/stereo_only", STEREO_NOISE_CELLS), ("/terrain_costmap/costmap", REPLAY_NOISE_CELLS)]
    {
        let (a, b) = (lethal_by_stamp(&clean, topic), lethal_by_stamp(&dirty, topic));
        let common: Vec<i64> = a.keys().filter(|k| b.contains_key(k)).copied().collect();
        assert!(
            common.len() * 10 >= a.len() * 9,
            "{topic}: with nonsense, {} of {} stamps mapped",
            common.len(),
            a.len()
        );
        let differ = common.iter().filter(|k| a[k] != b[k]).count();
        let most = common.iter().map(|k| a[k].abs_diff(b[k])).max().unwrap_or(0);
        eprintln!("{topic}: {} maps compared, {differ} differ in lethal cells, by at most {most}", common.len());
        let changed: Vec<(i64, usize, usize)> =
            common.iter().filter(|k| a[k].abs_diff(b[k]) > noise).map(|k| (*k, a[k], b[k])).collect();
        assert!(changed.is_empty(), "nonsense changed {topic} (stamp [ns], lethal cells without, with): {changed:?}");
    }
    let logs = std::fs::read_to_string(graph.home().join("log/latest/rosout.log")).unwrap_or_default();
    let by_stereo = if campaign.graph == Graph::OneProcess { SENSE_SAID_OF_CAMERAS } else { &[] };
    for said in SENSE_SAID.iter().chain(by_stereo) {
        assert!(logs.contains(said), "no node logged {said:?}; logs in {}", graph.home().display());
    }

    // A flood of lone left images: dropped, and counted where a user looks (the latched
    // status of the stage that drops them: nothing plays, so no /diagnostics goes out now).
    start_sense_inputs(graph, campaign, "flood", model, "sense_flood");
    let flood = sense_inputs_sent(graph, "sense_flood");
    assert_eq!(flood["lone_left_images"], 400, "{flood}");
    let (status, key) = if campaign.graph == Graph::OneProcess {
        ("/stereo/terrain_stereo/status", "unpaired_frames")
    } else {
        // The classifier takes the newest and labels what it can (~1 in 7 here): the rest skipped.
        ("/terrain_classifier/status", "images_skipped")
    };
    let counted = |line: &str| {
        let n = line.split(key).nth(1)?.split(|c: char| !c.is_ascii_digit() && c != ' ').next()?;
        n.trim().parse::<u64>().ok()
    };
    let line = graph
        .wait_for_message(status, Duration::from_secs(30), |m| counted(m).is_some_and(|n| n >= 300))
        .unwrap_or_else(|e| panic!("the flood is not counted as {key} on {status}: {e:#}"));
    eprintln!("after 400 lone left images, {status}: {}", line.trim());
}

#[test]
fn no_malformed_message_stops_a_node() {
    fuzz(&NODES_BEHIND_STEREO);
}

#[test]
fn no_malformed_message_stops_the_one_process() {
    fuzz(&ONE_PROCESS);
}

fn fuzz(campaign: &Campaign) {
    let _one = ONE_GRAPH.lock().unwrap_or_else(|e| e.into_inner());
    let backbone = "efficientnet-lite0/2";
    let s = Sample::open(campaign.name);
    let model = s.save(&sample::teach_model_on(&s.bag, &s.truth, sample::TEACH_FRAME, backbone).unwrap(), "model.json");
    let Sample { bag, work, .. } = s;

    let mut graph = RosGraph::start(&work).unwrap();
    for node in campaign.nodes {
        graph
            .output("rosparam", &["set", &format!("{}/max_message_bytes", node_path(node)), MAX_MESSAGE_BYTES])
            .unwrap();
    }
    let model_arg = model.display().to_string();
    let mut args =
        vec![("play", "false"), ("rviz", "false"), ("model", &model_arg), ("goal", "false"), ("backbone", backbone)];
    args.extend(campaign.graph.launch_args());
    graph.launch("terrain_nav", "replay.launch", &args).unwrap();
    for (topic, node) in graph_inputs(campaign.graph) {
        graph.wait_for_subscriber(topic, node, Duration::from_secs(60)).unwrap();
    }
    let classifier = campaign.graph.node("/terrain_classifier");
    graph.wait_for_subscriber("/terrain_classifier/model", classifier, Duration::from_secs(60)).unwrap();

    let (first, _) = map_a_stretch(&mut graph, &bag, &work, 0);
    eprintln!("before fuzzing: {first:?}");
    assert!(first.values().all(|&c| c > 0), "every stage publishes on the sample bag: {first:?}");
    // Well-formed nonsense first (#39), while the graph is as a user's would be.
    senseless_inputs_change_no_map(&mut graph, campaign, &bag, &work, &model);
    let pids = node_pids(&graph, campaign.nodes);
    assert_eq!(pids.len(), campaign.nodes.len(), "every node runs: {pids:?}");
    let rss0: BTreeMap<&str, u64> = pids.iter().map(|(&n, &p)| (n, rss_kb(p).unwrap())).collect();

    let fuzzer = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/tcpros_fuzz.py");
    let fuzzed = campaign.nodes.iter().map(|n| node_path(n)).collect::<Vec<_>>().join(",");
    let mut total = 0usize;
    // TERRAIN_NAV_FUZZ_FAMILIES=wire,frames runs only those (to chase one finding).
    let chosen = std::env::var("TERRAIN_NAV_FUZZ_FAMILIES").unwrap_or_default();
    let families: Vec<&str> = ["values", "wire", "truncated", "frames"]
        .into_iter()
        .filter(|f| chosen.is_empty() || chosen.split(',').any(|c| c == *f))
        .collect();
    let mut ran = Vec::new();
    for family in families {
        let out = graph
            .command("timeout")
            .args(["600", "/usr/bin/python3"])
            .arg(&fuzzer)
            .args([
                "--family",
                family,
                "--count",
                campaign.count,
                "--seed",
                "17",
                "--nodes",
                &fuzzed,
                "--template-text",
            ])
            .arg(&model)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "fuzzer ({family}) failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
        let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let sent: usize = lines.iter().map(|l| l["sent"].as_u64().unwrap() as usize).sum();
        let topics: Vec<&str> = lines.iter().map(|l| l["topic"].as_str().unwrap()).collect();
        eprintln!("{family}: {sent} messages on {} topics {topics:?}", topics.len());
        // Each node's camera, map and command inputs were reached.
        for t in campaign.reached {
            assert!(topics.contains(t), "{family} did not reach {t}: {topics:?}");
        }
        if family != "frames" {
            let count: usize = campaign.count.parse().unwrap();
            assert!(sent >= topics.len() * count, "{family}: {sent} sent");
        }
        total += sent;

        let now = node_pids(&graph, campaign.nodes);
        for (n, p) in &pids {
            assert_eq!(now.get(n), Some(p), "{n} died during the {family} family; logs in {}", graph.home().display());
        }
        for (n, p) in &pids {
            let rss = rss_kb(*p).unwrap();
            eprintln!("  after {family}, {n}: {} MiB (first stretch {} MiB)", rss / 1024, rss0[n] / 1024);
            assert!(
                rss as f64 <= rss0[n] as f64 * RSS_FACTOR + RSS_SLACK_KB as f64,
                "{n} grew to {rss} kB from {} kB after {family}",
                rss0[n]
            );
        }
        ran.push(family);
    }
    let (counts, _) = map_a_stretch(&mut graph, &bag, &work, 1);
    eprintln!("after {ran:?}: {counts:?}");
    for t in OUTPUTS {
        // Half of the first stretch's count: the same bag, a busier machine at worst.
        assert!(
            counts[*t] * 2 >= first[*t],
            "after the families {ran:?} {t} published {} (first stretch {}); logs in {}",
            counts[*t],
            first[*t],
            graph.home().display()
        );
    }
    if ran.contains(&"frames") {
        // The frames the transport skipped as too large are counted where a user looks (#39).
        let status = graph.wait_for_message("/terrain_costmap/status", Duration::from_secs(30), |_| true).unwrap();
        assert!(status.contains("messages_too_large"), "the cost map's status counts them: {status}");
    }
    eprintln!("{total} malformed messages and frames in all");
    assert!(total >= campaign.min_total, "{total} messages, fewer than {}", campaign.min_total);
    // The nodes said what was wrong: the wire decoder's reports reached rosout.
    let logs = std::fs::read_to_string(graph.home().join("log/latest/rosout.log")).unwrap_or_default();
    for said in campaign.said {
        assert!(logs.contains(said), "no node logged {said:?}; logs in {}", graph.home().display());
    }
    graph.shut_down().unwrap();
    std::fs::remove_dir_all(&work).ok();
}

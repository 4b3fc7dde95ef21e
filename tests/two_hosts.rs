//! Robot and laptop on two hosts (#17): two network namespaces joined by a veth pair, made and
//! deleted by this test (it runs as root, as CI does), with traffic only between them. The
//! robot runs the master and the classifier; the laptop pushes a model with `ROS_IP` set (the
//! push crosses and is acknowledged, and the acknowledgement comes back), then without it (the
//! push fails after its timeout, naming ROS_IP, never with a stale "acknowledged"); the
//! laptop's teaching page refuses to start off loopback without a token, and with one refuses
//! the robot's requests that lack it.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use terrain_replay::sample;
use terrain_tests::{acknowledged_version, Sample};

const MASTER_PORT: u16 = 11311;
const PAGE_PORT: u16 = 8765;
/// The classifier's backbone: half resolution, as the model must be trained on the same.
const BACKBONE: &str = "efficientnet-lite0/2";

/// Two namespaces, `robot` at .1 and `laptop` at .2 of a /24 of their own, and what runs in them.
struct Hosts {
    robot: String,
    laptop: String,
    subnet: String,
    dir: PathBuf,
    children: Vec<Child>,
}

fn sh(args: &[&str]) {
    let out = Command::new(args[0]).args(&args[1..]).output().unwrap_or_else(|e| panic!("{args:?}: {e}"));
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

impl Hosts {
    fn new(dir: &Path) -> Self {
        let id = std::process::id() % 100_000;
        let (robot, laptop) = (format!("tn_robot_{id}"), format!("tn_laptop_{id}"));
        let subnet = format!("10.231.{}", id % 250);
        let hosts = Hosts {
            robot: robot.clone(),
            laptop: laptop.clone(),
            subnet: subnet.clone(),
            dir: dir.to_path_buf(),
            children: Vec::new(),
        };
        let (vr, vl) = (format!("tnr{id}"), format!("tnl{id}"));
        sh(&["ip", "netns", "add", &robot]);
        sh(&["ip", "netns", "add", &laptop]);
        sh(&["ip", "link", "add", &vr, "netns", &robot, "type", "veth", "peer", "name", &vl, "netns", &laptop]);
        for (ns, dev, host) in [(&robot, &vr, 1), (&laptop, &vl, 2)] {
            sh(&["ip", "-n", ns, "addr", "add", &format!("{subnet}.{host}/24"), "dev", dev]);
            sh(&["ip", "-n", ns, "link", "set", dev, "up"]);
            sh(&["ip", "-n", ns, "link", "set", "lo", "up"]);
        }
        hosts
    }

    fn ip(&self, robot: bool) -> String {
        format!("{}.{}", self.subnet, if robot { 1 } else { 2 })
    }

    /// A command in one host's namespace with its ROS environment; `ros_ip`: whether it
    /// advertises its address (without, it advertises the machine's host name, as a laptop
    /// whose user did not set ROS_IP).
    fn command(&self, robot: bool, ros_ip: bool, args: &[&str]) -> Command {
        let ns = if robot { &self.robot } else { &self.laptop };
        let home = self.dir.join(if robot { "robot" } else { "laptop" });
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).args(args);
        c.env("ROS_MASTER_URI", format!("http://{}:{MASTER_PORT}", self.ip(true)))
            .env("ROS_HOME", &home)
            .env("ROS_LOG_DIR", home.join("log"))
            .env_remove("ROS_HOSTNAME")
            .env_remove("ROS_NAMESPACE")
            .stdin(Stdio::null());
        if ros_ip {
            c.env("ROS_IP", self.ip(robot));
        } else {
            c.env_remove("ROS_IP");
        }
        c
    }

    fn spawn(&mut self, robot: bool, name: &str, args: &[&str]) {
        let log = std::fs::File::create(self.dir.join(format!("{name}.out"))).unwrap();
        let child = self.command(robot, true, args).stdout(log.try_clone().unwrap()).stderr(log).spawn().unwrap();
        self.children.push(child);
    }

    fn log_of(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(format!("{name}.out"))).unwrap_or_default()
    }

    fn run(&self, robot: bool, ros_ip: bool, args: &[&str]) -> Output {
        self.command(robot, ros_ip, args).output().unwrap()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.robot, &self.laptop] {
            // Everything still running in the namespace (roscore's children too), then the namespace.
            let pids = Command::new("ip")
                .args(["netns", "pids", ns])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
                .unwrap_or_default();
            for pid in pids.split_whitespace() {
                let _ = Command::new("kill").args(["-INT", pid]).status();
            }
        }
        std::thread::sleep(Duration::from_secs(2));
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        for ns in [&self.robot, &self.laptop] {
            let pids = Command::new("ip")
                .args(["netns", "pids", ns])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
                .unwrap_or_default();
            for pid in pids.split_whitespace() {
                let _ = Command::new("kill").args(["-KILL", pid]).status();
            }
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

fn wait_until(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if ok() {
            return;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    panic!("timed out waiting for {what}");
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// The HTTP status of a GET from the robot's namespace (0: no answer).
fn http_status_from_robot(h: &Hosts, url: &str) -> u16 {
    let script = format!("import urllib.request, urllib.error\ntry:\n    print(urllib.request.urlopen({url:?}, timeout=5).status)\nexcept urllib.error.HTTPError as e:\n    print(e.code)\nexcept Exception:\n    print(0)");
    let o = h.run(true, true, &["/usr/bin/python3", "-c", &script]);
    text(&o).0.trim().parse().unwrap_or(0)
}

#[test]
fn robot_and_laptop_on_two_hosts() {
    let s = Sample::open("two_hosts");
    let model = s.save(&sample::teach_model_on(&s.bag, &s.truth, sample::TEACH_FRAME, BACKBONE).unwrap(), "model.json");
    let model = model.display().to_string();
    let mut h = Hosts::new(&s.work);

    h.spawn(true, "roscore", &["roscore", "-p", &MASTER_PORT.to_string()]);
    wait_until("the robot's master, from the laptop", Duration::from_secs(60), || {
        h.run(false, true, &["rostopic", "list"]).status.success()
    });
    h.spawn(
        true,
        "classifier",
        &[
            "rosrun",
            "terrain_nav",
            "terrain_classifier",
            &format!("_backbone:={BACKBONE}"),
            "_threads:=1",
            "_device:=cpu",
        ],
    );
    wait_until("the classifier to subscribe to its model topic", Duration::from_secs(90), || {
        text(&h.run(false, true, &["rostopic", "info", "/terrain_classifier/model"])).0.contains("/terrain_classifier")
    });

    // With ROS_IP: the push crosses to the robot and its acknowledgement comes back.
    let pushed = h.run(false, true, &["rosrun", "terrain_nav", "push_model", &model, "--timeout=30"]);
    let (out, err) = text(&pushed);
    assert!(pushed.status.success(), "push with ROS_IP failed: {out} {err}");
    let version = acknowledged_version(&out).unwrap_or_else(|| panic!("{out}")).to_string();
    eprintln!("[two_hosts] laptop {} -> robot {}: {}", h.ip(false), h.ip(true), out.trim());
    let info = h.run(false, true, &["timeout", "20", "rostopic", "echo", "-n", "1", "/terrain_classifier/model_info"]);
    assert!(
        text(&info).0.contains(&format!("model {version} backbone {BACKBONE}")),
        "the laptop reads the robot's acknowledgement: {:?}",
        text(&info)
    );

    // Without ROS_IP the laptop advertises a name the robot cannot reach: the push fails,
    // though the acknowledgement of the same file's first push is latched there to be read.
    let lost = h.run(false, false, &["rosrun", "terrain_nav", "push_model", &model, "--timeout=8"]);
    let (out, err) = text(&lost);
    assert_eq!(lost.status.code(), Some(1), "a push without ROS_IP must fail: {out} {err}");
    assert!(
        !out.contains("acknowledged") && err.contains("no acknowledgement of this push") && err.contains("ROS_IP"),
        "{out} {err}"
    );
    eprintln!("[two_hosts] without ROS_IP: {}", err.trim());

    // The laptop's teaching page: off loopback, no token, no page; with one, token-less
    // requests from the robot are refused.
    let bind = format!("_bind:={}:{PAGE_PORT}", h.ip(false));
    h.spawn(false, "page_open", &["rosrun", "terrain_nav", "terrain_teach", &bind]);
    wait_until("the token-less page to refuse to start", Duration::from_secs(60), || {
        h.log_of("page_open").contains("not starting")
    });
    assert!(
        h.log_of("page_open").contains(&format!("refusing to serve on {}", h.ip(false))),
        "{}",
        h.log_of("page_open")
    );
    h.spawn(false, "page", &["rosrun", "terrain_nav", "terrain_teach", &bind, "_token:=s3cret"]);
    let page = format!("http://{}:{PAGE_PORT}/api/state", h.ip(false));
    wait_until("the page to answer the robot", Duration::from_secs(90), || http_status_from_robot(&h, &page) != 0);
    assert_eq!(http_status_from_robot(&h, &page), 401, "a request without the token");
    assert_eq!(http_status_from_robot(&h, &format!("{page}?token=s3cret")), 200, "with it");
    eprintln!("[two_hosts] the laptop's page from the robot: 401 without the token, 200 with it");
    drop(h);
    let left = Command::new("ip").args(["netns", "list"]).output().unwrap();
    assert!(
        !String::from_utf8_lossy(&left.stdout).contains(&format!("tn_robot_{}", std::process::id() % 100_000)),
        "the namespaces are gone"
    );
    std::fs::remove_dir_all(&s.work).ok();
}

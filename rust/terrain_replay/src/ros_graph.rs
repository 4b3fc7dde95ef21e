//! A private ROS graph for one test or one demo run: its own `roscore` on a free port, its own
//! ROS_HOME (logs), the launch files, `rosbag record` and `rosbag play` — real ROS tools, no mocks.
//!
//! Every process is started in its own process group and dies with the [`RosGraph`]: dropping it
//! (on success, on failure, on panic) sends SIGINT to each group, waits, then SIGKILLs what is
//! left. Children are also asked to get SIGTERM if this process dies first, so a killed test run
//! leaves no strays.

use anyhow::{anyhow, bail, Context, Result};
use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// rosbag play's wait between advertising its topics and the first message, for subscribers to
/// connect (rosbag's default, 0.2 s, can lose the first frames on a busy machine).
pub const PLAY_DELAY: Duration = Duration::from_secs(1);

pub struct RosGraph {
    port: u16,
    home: PathBuf,
    /// (what, child) in start order; torn down in reverse.
    children: Vec<(String, Child)>,
}

/// A running `rosbag record`; [`Recorder::stop`] closes the bag properly.
pub struct Recorder {
    child: Option<Child>,
    bag: PathBuf,
}

/// A TCP port on loopback that nothing listens on now (for a roscore, a page, a driver).
pub fn free_port() -> Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn signal_group(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's process group; no memory is touched.
    unsafe {
        libc::kill(-(child.id() as i32), sig);
    }
}

fn group_alive(child: &Child) -> bool {
    // SAFETY: signal 0 only checks that the group exists.
    unsafe { libc::kill(-(child.id() as i32), 0) == 0 }
}

/// SIGINT the whole group, wait up to `grace` for *every* process in it to exit (rosbag record's
/// python wrapper exits before its C++ recorder has written the index), then SIGKILL what is left.
/// Returns whether the group exited by itself.
fn stop_child(child: &mut Child, grace: Duration) -> bool {
    signal_group(child, libc::SIGINT);
    let deadline = Instant::now() + grace;
    let mut clean = false;
    while Instant::now() < deadline {
        let _ = child.try_wait(); // reap the leader so the group can empty
        if !group_alive(child) {
            clean = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    signal_group(child, libc::SIGKILL);
    let _ = child.wait();
    clean
}

impl RosGraph {
    /// Starts `roscore` on a free port with a fresh ROS_HOME under `work_dir`, and waits until
    /// the master and rosout answer.
    pub fn start(work_dir: &Path) -> Result<Self> {
        let port = free_port()?;
        let home = work_dir.join(format!("ros_home_{port}"));
        std::fs::create_dir_all(&home)?;
        let mut g = RosGraph { port, home, children: Vec::new() };
        let core = g.command("roscore").arg("-p").arg(port.to_string()).spawn_logged(&g.home, "roscore")?;
        g.children.push(("roscore".into(), core));
        g.wait_until(Duration::from_secs(30), "the master and /rosout", || {
            g.output("rosnode", &["list"]).map(|o| o.lines().any(|l| l.trim() == "/rosout")).unwrap_or(false)
        })?;
        Ok(g)
    }

    pub fn master_uri(&self) -> String {
        format!("http://localhost:{}", self.port)
    }

    /// The process ids of what this graph started and still holds (roscore, roslaunch, a goal's
    /// `rostopic pub`; not a [`Recorder`]); the nodes roslaunch runs are their descendants.
    pub fn pids(&self) -> Vec<u32> {
        self.children.iter().map(|(_, c)| c.id()).collect()
    }

    /// Where this graph's logs go (`roslaunch` logs under `log/`, each child's stdout beside it).
    pub fn home(&self) -> &Path {
        &self.home
    }

    /// A command with this graph's ROS environment (and nothing from the caller's ROS setup).
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("ROS_MASTER_URI", self.master_uri())
            .env("ROS_HOSTNAME", "localhost")
            .env("ROS_HOME", &self.home)
            .env("ROS_LOG_DIR", self.home.join("log"))
            .env_remove("ROS_IP")
            .env_remove("ROS_NAMESPACE")
            .stdin(Stdio::null());
        c
    }

    /// Runs a ROS command line tool to completion and returns its stdout.
    pub fn output(&self, program: &str, args: &[&str]) -> Result<String> {
        let out = self.command(program).args(args).output().with_context(|| format!("running {program}"))?;
        if !out.status.success() {
            // Both streams: clients print why they gave up on stdout, tools complain on stderr.
            let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
            let tail = |s: &str| {
                let lines: Vec<&str> = s.lines().collect();
                lines[lines.len().saturating_sub(20)..].join("\n")
            };
            bail!("{program} {args:?} failed ({}): {}\n(last of stdout: {})", out.status, stderr.trim(), tail(&stdout));
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    /// `roslaunch <package> <file> name:=value ...` in the background.
    pub fn launch(&mut self, package: &str, file: &str, args: &[(&str, &str)]) -> Result<()> {
        let mut c = self.command("roslaunch");
        c.arg(package).arg(file).arg(format!("-p{}", self.port)).arg("--wait");
        for (k, v) in args {
            c.arg(format!("{k}:={v}"));
        }
        let child = c.spawn_logged(&self.home, &format!("roslaunch_{file}"))?;
        self.children.push((format!("roslaunch {file}"), child));
        Ok(())
    }

    /// Starts any program (a node via `rosrun`, say) in this graph, torn down with it.
    pub fn spawn(&mut self, name: &str, program: &str, args: &[&str]) -> Result<()> {
        let child = self.command(program).args(args).spawn_logged(&self.home, name)?;
        self.children.push((name.to_string(), child));
        Ok(())
    }

    /// The exit status of a spawned program, if it has exited.
    pub fn exit_status(&mut self, name: &str) -> Option<std::process::ExitStatus> {
        let (_, c) = self.children.iter_mut().find(|(n, _)| n == name)?;
        c.try_wait().ok().flatten()
    }

    /// As [`RosGraph::exit_status`], for a program meant to end (a script feeding the graph):
    /// once it has, the graph stops watching it, so waiting for the nodes does not take its end
    /// for a death.
    pub fn finished(&mut self, name: &str) -> Option<std::process::ExitStatus> {
        let status = self.exit_status(name)?;
        self.children.retain(|(n, _)| n != name);
        Some(status)
    }

    /// What a spawned program printed so far.
    pub fn log_of(&self, name: &str) -> String {
        std::fs::read_to_string(self.home.join(format!("{name}.out"))).unwrap_or_default()
    }

    /// Polls `rostopic echo -n 1 <topic>` until its text satisfies `ok` (or times out).
    pub fn wait_for_message(&self, topic: &str, timeout: Duration, ok: impl Fn(&str) -> bool) -> Result<String> {
        let mut last = String::new();
        let found = self.wait_until(timeout, &format!("a message on {topic}"), || {
            last = self.output("timeout", &["5", "rostopic", "echo", "-n", "1", topic]).unwrap_or_default();
            ok(&last)
        });
        found.map(|_| last.clone()).with_context(|| format!("last seen on {topic}: {last:?}"))
    }

    /// Starts `rosbag record` of `topics` into `bag` and waits until it subscribes to each.
    pub fn record(&mut self, topics: &[&str], bag: &Path) -> Result<Recorder> {
        let mut c = self.command("rosbag");
        c.arg("record").arg("-O").arg(bag).arg("__name:=terrain_recorder").args(topics);
        let child = c.spawn_logged(&self.home, "rosbag_record")?;
        let rec = Recorder { child: Some(child), bag: bag.to_path_buf() };
        for t in topics {
            self.wait_for_subscriber(t, "/terrain_recorder", Duration::from_secs(60))?;
        }
        Ok(rec)
    }

    /// Waits until `node` subscribes to `topic` (e.g. a node of the launch file to its input).
    pub fn wait_for_subscriber(&self, topic: &str, node: &str, timeout: Duration) -> Result<()> {
        self.wait_until(timeout, &format!("{node} to subscribe to {topic}"), || {
            self.output("rostopic", &["info", topic])
                .map(|info| subscribers(&info).iter().any(|s| s == node))
                .unwrap_or(false)
        })
    }

    /// `rosbag play --clock` to the end (with a deadline): the bag drives sim time.
    /// `seconds`: play only the bag's first this many seconds (`rosbag play -u`).
    pub fn play(&self, bag: &Path, rate: f64, seconds: Option<f64>, timeout: Duration) -> Result<()> {
        self.play_then(bag, rate, seconds, timeout, || {})
    }

    /// As [`RosGraph::play`], calling `started` once rosbag's [`PLAY_DELAY`] has passed (about
    /// when its first message goes out; its own start-up adds a few tenths of a second).
    pub fn play_then(
        &self,
        bag: &Path,
        rate: f64,
        seconds: Option<f64>,
        timeout: Duration,
        started: impl FnOnce(),
    ) -> Result<()> {
        let mut c = self.command("rosbag");
        c.arg("play").arg("--clock").arg("--quiet").arg(format!("--delay={}", PLAY_DELAY.as_secs_f64()));
        c.arg(format!("--rate={rate}"));
        if let Some(s) = seconds {
            c.arg(format!("--duration={s}"));
        }
        c.arg(bag);
        let mut child = c.spawn_logged(&self.home, "rosbag_play")?;
        let spawned = Instant::now();
        let deadline = spawned + timeout;
        let mut started = Some(started);
        loop {
            if spawned.elapsed() >= PLAY_DELAY {
                if let Some(f) = started.take() {
                    f();
                }
            }
            if let Some(status) = child.try_wait()? {
                if !status.success() {
                    bail!("rosbag play {} failed: {status} (log in {})", bag.display(), self.home.display());
                }
                return Ok(());
            }
            if Instant::now() > deadline {
                stop_child(&mut child, Duration::from_secs(2));
                bail!("rosbag play {} did not finish in {timeout:?}", bag.display());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    pub fn wait_until(&self, timeout: Duration, what: &str, mut ready: impl FnMut() -> bool) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if ready() {
                return Ok(());
            }
            if let Some(dead) = self.dead_child() {
                bail!("{dead} exited while waiting for {what}; logs in {}", self.home.display());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        Err(anyhow!("timed out after {timeout:?} waiting for {what}; logs in {}", self.home.display()))
    }

    fn dead_child(&self) -> Option<String> {
        // try_wait needs &mut; peek through /proc instead so waiting stays &self.
        self.children
            .iter()
            .find(|(_, c)| !Path::new(&format!("/proc/{}", c.id())).exists() || is_zombie(c.id()))
            .map(|(w, _)| w.clone())
    }
}

fn is_zombie(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map_or(true, |s| {
        crate::cpu::stat_fields(&s).is_some_and(|f| f.first().is_some_and(|state| state.starts_with('Z')))
    })
}

/// Node names under "Subscribers:" in `rostopic info` output.
fn subscribers(info: &str) -> Vec<String> {
    info.split("Subscribers:")
        .nth(1)
        .unwrap_or("")
        .lines()
        .filter_map(|l| l.trim().strip_prefix("* "))
        .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
        .collect()
}

impl Recorder {
    /// SIGINT the recorder so it writes its index, and return the finished bag.
    pub fn stop(mut self) -> Result<PathBuf> {
        let mut child = self.child.take().expect("recorder runs until stopped");
        if !stop_child(&mut child, Duration::from_secs(30)) {
            bail!("rosbag record did not stop on SIGINT");
        }
        if !self.bag.exists() {
            bail!("rosbag record left no {}", self.bag.display());
        }
        Ok(self.bag.clone())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            stop_child(&mut c, Duration::from_secs(10));
        }
    }
}

impl RosGraph {
    /// Processes still running with this graph's `ROS_MASTER_URI`, as (pid, command line).
    /// roslaunch starts every node in a session of its own, so a node that ignores the
    /// shutdown outlives its launcher's process group.
    pub fn survivors(&self) -> Vec<(i32, String)> {
        // roslaunch hands its nodes the URI its own way (a trailing slash, another host name
        // for this machine): the port is what identifies the master.
        let ours = |v: &[u8]| {
            let v = String::from_utf8_lossy(v);
            v.strip_prefix("ROS_MASTER_URI=http://")
                .and_then(|rest| rest.split_once(':'))
                .is_some_and(|(_, port)| port.trim_end_matches('/') == self.port.to_string())
        };
        let me = std::process::id() as i32;
        let Ok(dir) = std::fs::read_dir("/proc") else { return Vec::new() };
        dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
            .filter(|&pid| pid != me)
            .filter(|pid| {
                std::fs::read(format!("/proc/{pid}/environ")).is_ok_and(|env| env.split(|&b| b == 0).any(ours))
            })
            .map(|pid| {
                (
                    pid,
                    std::fs::read(format!("/proc/{pid}/cmdline"))
                        .map(|c| String::from_utf8_lossy(&c).replace('\0', " ").trim().to_string())
                        .unwrap_or_default(),
                )
            })
            .collect()
    }

    /// Stops every process in start order's reverse, then kills (and names on stderr) any
    /// process of this graph that outlived its launcher; returns their command lines.
    fn teardown(&mut self) -> Vec<String> {
        while let Some((_, mut child)) = self.children.pop() {
            stop_child(&mut child, Duration::from_secs(10));
        }
        let survivors = self.survivors();
        for (pid, cmd) in &survivors {
            eprintln!("terrain_replay: killing {pid}, left running after its graph stopped: {cmd}");
            // SAFETY: kill(2) on a process of this graph (it carries our master's URI).
            unsafe {
                libc::kill(*pid, libc::SIGKILL);
            }
        }
        survivors.into_iter().map(|(_, cmd)| cmd).collect()
    }

    /// Shuts the graph down as Ctrl-C would, and fails naming any process that did not exit
    /// on its own (it has been killed).
    pub fn shut_down(mut self) -> Result<()> {
        let left = self.teardown();
        if !left.is_empty() {
            bail!("{} process(es) did not exit when the graph shut down: {}", left.len(), left.join("; "));
        }
        Ok(())
    }
}

impl Drop for RosGraph {
    fn drop(&mut self) {
        let _ = self.teardown();
    }
}

trait SpawnLogged {
    fn spawn_logged(&mut self, home: &Path, name: &str) -> Result<Child>;
}

impl SpawnLogged for Command {
    /// Spawns in a new process group, stdout+stderr to `<home>/<name>.out`, and asks the kernel
    /// to SIGTERM the child if this thread's process dies first.
    fn spawn_logged(&mut self, home: &Path, name: &str) -> Result<Child> {
        let log = std::fs::File::create(home.join(format!("{name}.out")))?;
        self.stdout(log.try_clone()?).stderr(log).process_group(0);
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            self.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        self.spawn().with_context(|| format!("starting {name} (is scripts/setup.sh done and scripts/env.sh sourced?)"))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn parses_rostopic_info_subscribers() {
        let info = "Type: sensor_msgs/Image\n\nPublishers: \n * /play (http://localhost:1/)\n\nSubscribers: \n * /stereo/stereo_image_proc (http://localhost:2/)\n * /rec (http://localhost:3/)\n";
        assert_eq!(super::subscribers(info), ["/stereo/stereo_image_proc", "/rec"]);
    }
}

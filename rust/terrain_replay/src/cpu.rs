//! How much CPU a replay's graph took while the bag played, read from Linux's `/proc`: per
//! process (by ROS node name where it has one) and for the whole machine. A stage that drops
//! frames while the machine still has idle time is waiting on its own critical path, not on the
//! CPU; one that drops them with the machine busy needs less work per frame. `replay_bench`
//! prints both beside its frame counts.

use anyhow::{Context, Result};
use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

/// CPU time a process had used at one moment [clock ticks].
#[derive(Debug, Clone, PartialEq)]
struct ProcessTime {
    name: String,
    ticks: u64,
}

/// The machine's and some processes' CPU time at one moment.
#[derive(Debug, Clone)]
pub struct CpuSnapshot {
    at: Instant,
    /// The machine's ticks: all of them, and those idle (idle + iowait), summed over its cores.
    machine_total: u64,
    machine_idle: u64,
    machine_cores: usize,
    processes: HashMap<u32, ProcessTime>,
}

/// What was used between two snapshots.
#[derive(Debug, Clone, PartialEq)]
pub struct CpuUse {
    pub wall_s: f64,
    /// Cores the machine has (as `/proc/stat` counts them), and how many of them were busy on
    /// average.
    pub machine_cores: usize,
    pub machine_busy_cores: f64,
    /// Per process name (a ROS node's `__name`, else its command name), busiest first: cores
    /// used on average over the interval.
    pub processes: Vec<(String, f64)>,
}

impl CpuUse {
    /// Cores the listed processes used together.
    pub fn graph_cores(&self) -> f64 {
        self.processes.iter().map(|(_, c)| c).sum()
    }
}

/// The fields of a `/proc/<pid>/stat` line after the command name, from its state on (`None`
/// for a line without a name). The name sits in parentheses and may itself hold spaces and
/// parentheses, so the fields are counted from the last `)`.
pub(crate) fn stat_fields(stat: &str) -> Option<Vec<&str>> {
    Some(stat[stat.rfind(')')? + 1..].split_whitespace().collect())
}

/// `/proc/<pid>/stat` → (parent pid, user + system ticks).
fn parse_stat(stat: &str) -> Option<(u32, u64)> {
    let f = stat_fields(stat)?;
    // State, ppid, pgrp, session, tty_nr, tpgid, flags, minflt, cminflt, majflt, cmajflt,
    // utime, stime.
    let ppid = f.get(1)?.parse().ok()?;
    let (utime, stime): (u64, u64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((ppid, utime + stime))
}

/// The name a process goes by here: a ROS node's `__name:=` argument, else its program's file
/// name (from the NUL-separated `cmdline`), else `comm`.
fn process_name(cmdline: &[u8], comm: &str) -> String {
    // cmdline ends in a NUL: the empty piece after it is no argument.
    let args: Vec<&str> =
        cmdline.split(|&b| b == 0).filter(|a| !a.is_empty()).filter_map(|a| std::str::from_utf8(a).ok()).collect();
    if let Some(n) = args.iter().find_map(|a| a.strip_prefix("__name:=")) {
        return n.to_string();
    }
    match args.first().and_then(|a| a.rsplit('/').next()).filter(|a| !a.is_empty()) {
        // An interpreter runs ROS's Python tools: name them by their script.
        Some("python3" | "python") => args.get(1).and_then(|a| a.rsplit('/').next()).unwrap_or(comm.trim()).to_string(),
        Some(program) => program.to_string(),
        None => comm.trim().to_string(),
    }
}

/// `/proc/stat` → (all ticks, idle + iowait ticks, summed over the cores; the cores it counts).
fn parse_machine(stat: &str) -> Option<(u64, u64, usize)> {
    let line = stat.lines().next()?.strip_prefix("cpu ")?;
    let v: Vec<u64> = line.split_whitespace().map(|x| x.parse().ok()).collect::<Option<_>>()?;
    // user nice system idle iowait irq softirq steal [guest guest_nice]: guest time is counted
    // in user time already.
    let total = v.iter().take(8).sum();
    let cores = stat
        .lines()
        .filter(|l| l.strip_prefix("cpu").is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit())))
        .count();
    Some((total, v.get(3)? + v.get(4).unwrap_or(&0), cores.max(1)))
}

impl CpuSnapshot {
    /// The machine now, and `roots` with every process descended from them.
    pub fn take(roots: &[u32]) -> Result<CpuSnapshot> {
        let at = Instant::now();
        let (machine_total, machine_idle, machine_cores) =
            parse_machine(&std::fs::read_to_string("/proc/stat").context("reading /proc/stat")?)
                .context("parsing /proc/stat")?;
        let mut all: HashMap<u32, (u32, u64)> = HashMap::new();
        for entry in std::fs::read_dir("/proc").context("listing /proc")?.flatten() {
            let Some(pid) = entry.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
            // A process may end between the listing and the read: it is simply not counted.
            if let Some(parsed) =
                std::fs::read_to_string(entry.path().join("stat")).ok().as_deref().and_then(parse_stat)
            {
                all.insert(pid, parsed);
            }
        }
        let mut children: HashMap<u32, Vec<u32>> = HashMap::new();
        for (&pid, &(ppid, _)) in &all {
            children.entry(ppid).or_default().push(pid);
        }
        let mut processes = HashMap::new();
        let mut todo: Vec<u32> = roots.iter().copied().filter(|p| all.contains_key(p)).collect();
        while let Some(pid) = todo.pop() {
            if processes.contains_key(&pid) {
                continue;
            }
            let dir = format!("/proc/{pid}");
            let comm = std::fs::read_to_string(format!("{dir}/comm")).unwrap_or_default();
            let cmdline = std::fs::read(format!("{dir}/cmdline")).unwrap_or_default();
            processes.insert(pid, ProcessTime { name: process_name(&cmdline, &comm), ticks: all[&pid].1 });
            todo.extend(children.get(&pid).into_iter().flatten());
        }
        Ok(CpuSnapshot { at, machine_total, machine_idle, machine_cores, processes })
    }

    /// What was used from `self` to `later`. A process there that was not here started in
    /// between and counts from zero; one that ended in between is not counted.
    pub fn until(&self, later: &CpuSnapshot) -> CpuUse {
        let wall_s = later.at.duration_since(self.at).as_secs_f64().max(1e-9);
        // SAFETY: sysconf reads a constant of the running system.
        let tick_s = 1.0 / (unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64);
        let cores = later.machine_cores;
        let total = later.machine_total.saturating_sub(self.machine_total).max(1) as f64;
        let idle = later.machine_idle.saturating_sub(self.machine_idle) as f64;
        let mut by_name: BTreeMap<String, f64> = BTreeMap::new();
        for (pid, p) in &later.processes {
            let before = self.processes.get(pid).filter(|q| q.name == p.name).map_or(0, |q| q.ticks);
            *by_name.entry(p.name.clone()).or_default() += p.ticks.saturating_sub(before) as f64 * tick_s / wall_s;
        }
        let mut processes: Vec<(String, f64)> = by_name.into_iter().filter(|(_, c)| *c > 0.0).collect();
        processes.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        CpuUse { wall_s, machine_cores: cores, machine_busy_cores: (1.0 - idle / total) * cores as f64, processes }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn stat_lines_parse_with_spaces_and_parentheses_in_the_name() {
        let line = "4242 (sub /stereo/(l) x) S 17 4242 4242 0 -1 4194560 123 0 0 0 250 31 0 0 20 0 9 0 555";
        assert_eq!(parse_stat(line), Some((17, 281)));
        assert_eq!(parse_stat("1 (init) S"), None, "a truncated line is not read as zero");
        let machine = "cpu  100 5 20 300 7 1 2 3 40 0\ncpu0 50 2 10 150 3 0 1 1 20 0\n";
        assert_eq!(parse_machine(machine), Some((438, 307, 1)));
        assert_eq!(parse_machine("intr 1 2 3"), None);
    }

    #[test]
    fn processes_go_by_their_ros_node_name_or_their_program() {
        let node = b"/work/catkin_ws/devel/lib/terrain_nav/terrain_perception\0/cmd_vel:=/x\0__name:=terrain_perception\0__log:=/tmp/a.log\0";
        assert_eq!(process_name(node, "terrain_percept\n"), "terrain_perception");
        assert_eq!(process_name(b"/usr/bin/python3\0/usr/bin/roslaunch\0terrain_nav\0", "roslaunch\n"), "roslaunch");
        assert_eq!(process_name(b"/usr/lib/rosbag/record\0-O\0x.bag\0", "record\n"), "record");
        assert_eq!(process_name(b"", "kworker/0:1\n"), "kworker/0:1", "a kernel thread has no cmdline");
        assert_eq!(process_name(b"/usr/bin/python3\0", "python3\n"), "python3", "an interpreter without a script");
    }

    #[test]
    fn a_busy_descendant_is_counted_under_its_name_and_a_sleeping_one_is_not() {
        // Grandchildren of this test, each under a shell of its own process group: one
        // spins, one sleeps. Both groups are killed whole, however the test ends.
        struct Group(std::process::Child);
        impl Drop for Group {
            fn drop(&mut self) {
                // SAFETY: kill(2) on the process group this test started; no memory is touched.
                unsafe { libc::kill(-(self.0.id() as i32), libc::SIGKILL) };
                self.0.wait().ok();
            }
        }
        let spawn = |script: &str| {
            use std::os::unix::process::CommandExt;
            let inner = format!("sh -c '{script}' & wait");
            Group(std::process::Command::new("sh").args(["-c", &inner]).process_group(0).spawn().unwrap())
        };
        let groups = [spawn("while :; do :; done"), spawn("exec sleep 5")];
        std::thread::sleep(Duration::from_millis(100));
        let me = std::process::id();
        let before = CpuSnapshot::take(&[me]).unwrap();
        std::thread::sleep(Duration::from_millis(700));
        let used = before.until(&CpuSnapshot::take(&[me]).unwrap());
        drop(groups);
        let cores = |name: &str| used.processes.iter().find(|(n, _)| n == name).map_or(0.0, |(_, c)| *c);
        // Even on a loaded 2-core CI machine a spinning shell gets well over 5 % of a core.
        assert!(cores("sh") > 0.05, "the spinning shell: {used:?}");
        assert!(cores("sleep") < 0.02, "the sleeper: {used:?}");
        assert!(used.graph_cores() >= cores("sh"));
        assert!(used.machine_busy_cores > 0.0 && used.machine_busy_cores <= used.machine_cores as f64 + 1e-9);
        assert!((0.7..5.0).contains(&used.wall_s), "{used:?}");
    }
}

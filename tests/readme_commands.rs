//! The README's commands run as written: every shell block marked `<!-- runnable -->` is run from
//! the repository root and must succeed, and every `roslaunch terrain_nav X.launch arg:=…` in
//! any block names a launch file that exists and arguments it declares.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A shell block of the README: its text and whether it is marked runnable.
struct Block {
    text: String,
    runnable: bool,
}

/// The README's ```bash blocks; a block is runnable when the line before its fence is
/// `<!-- runnable -->`.
fn shell_blocks(markdown: &str) -> Vec<Block> {
    let mut blocks = Vec::new();
    let mut previous = "";
    let mut lines = markdown.lines();
    while let Some(line) = lines.next() {
        if line.trim_start().starts_with("```bash") {
            let runnable = previous.trim() == "<!-- runnable -->";
            let text: Vec<&str> = lines.by_ref().take_while(|l| !l.trim_start().starts_with("```")).collect();
            blocks.push(Block { text: text.join("\n"), runnable });
        }
        if !line.trim().is_empty() {
            previous = line;
        }
    }
    blocks
}

/// The commands of a block, continuation lines (`\` at the end) joined.
fn commands(block: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut current = String::new();
    for line in block.lines() {
        let line = line.split(" # ").next().unwrap_or("").trim_end();
        match line.strip_suffix('\\') {
            Some(head) => current.push_str(head),
            None => {
                current.push_str(line);
                out.push(std::mem::take(&mut current));
            }
        }
    }
    out
}

/// The `<arg name="…">`s a launch file declares.
fn launch_args(file: &Path) -> BTreeSet<String> {
    let xml = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    xml.split("<arg name=\"").skip(1).filter_map(|s| s.split('"').next()).map(str::to_string).collect()
}

/// What is wrong with the `roslaunch terrain_nav …` commands of `block`.
fn launch_problems(block: &str) -> Vec<String> {
    let mut problems = Vec::new();
    for command in commands(block) {
        let words: Vec<&str> = command.split_whitespace().collect();
        let Some(at) = words.windows(2).position(|w| w == ["roslaunch", "terrain_nav"]) else { continue };
        let Some(file) = words.get(at + 2) else {
            problems.push(format!("`{command}`: no launch file"));
            continue;
        };
        let path = root().join("launch").join(file);
        if !path.is_file() {
            problems.push(format!("`{command}`: there is no launch/{file}"));
            continue;
        }
        let declared = launch_args(&path);
        for arg in words[at + 3..].iter().filter_map(|w| w.split_once(":=").map(|(name, _)| name)) {
            if !declared.contains(arg) {
                problems.push(format!("`{command}`: launch/{file} has no argument {arg}"));
            }
        }
    }
    problems
}

#[test]
fn the_readmes_launch_commands_name_real_files_and_arguments() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let blocks = shell_blocks(&readme);
    let problems: Vec<String> = blocks.iter().flat_map(|b| launch_problems(&b.text)).collect();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    let launches =
        blocks.iter().flat_map(|b| commands(&b.text)).filter(|c| c.contains("roslaunch terrain_nav")).count();
    assert!(launches >= 5, "only {launches} roslaunch commands found: the parser has lost them");
    // The check sees a wrong argument and a missing file.
    assert_eq!(launch_problems("roslaunch terrain_nav robot.launch no_such_arg:=1 \\\n  camera:=x").len(), 1);
    assert_eq!(launch_problems("roslaunch terrain_nav gone.launch").len(), 1);
}

#[test]
fn the_readmes_runnable_blocks_run_as_written() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let runnable: Vec<Block> = shell_blocks(&readme).into_iter().filter(|b| b.runnable).collect();
    assert!(runnable.len() >= 2, "the README marks only {} blocks runnable", runnable.len());
    let _ = std::fs::remove_dir_all(root().join("out/readme"));
    for block in &runnable {
        eprintln!("[readme] running:\n{}", block.text);
        let run =
            Command::new("bash").args(["-euo", "pipefail", "-c", &block.text]).current_dir(root()).output().unwrap();
        let log = String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
        eprintln!("{log}");
        assert!(run.status.success(), "this README block failed ({}):\n{}\n{log}", run.status, block.text);
    }
    // What the blocks say they write is there.
    for written in [
        "out/readme/floor.json",
        "out/readme/frame_20121214T142256.332395_labels.png",
        "out/readme/frame_20121214T142256.332395_overlay.png",
        "out/readme/run/costmap.png",
        "out/readme/run/summary.json",
    ] {
        assert!(root().join(written).is_file(), "the README's blocks did not write {written}");
    }
}

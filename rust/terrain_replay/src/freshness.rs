//! Whether the node binaries roslaunch runs were built from the sources as they are. roslaunch
//! finds terrain_nav's nodes as links to `target/release/<node>`; `cargo run --bin replay_bench`
//! rebuilds the bench, not the nodes, so a bench run after an edit would measure the old nodes
//! unless something says so (two bench runs here did, on 2026-12-17: their nodes were a day old).

use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// Sources every node is built from besides its crates': the C++ bridge and the patched rosrust.
const SHARED_SOURCES: &[&str] = &["cpp", "third_party/rosrust/src"];

/// The workspace crates the nodes are built from: `terrain_nodes` and, transitively, the
/// `terrain_*` crates in each one's `[dependencies]` and `[build-dependencies]` (a change to
/// the replay harness or the CLI leaves the nodes as they are, and cargo does not relink them).
fn node_crates(root: &Path) -> Vec<String> {
    let mut crates = vec!["terrain_nodes".to_string()];
    let mut i = 0;
    while i < crates.len() {
        let manifest =
            std::fs::read_to_string(root.join("rust").join(&crates[i]).join("Cargo.toml")).unwrap_or_default();
        let mut in_deps = false;
        for line in manifest.lines().map(str::trim) {
            if line.starts_with('[') {
                in_deps = line == "[dependencies]" || line == "[build-dependencies]";
            } else if in_deps && line.starts_with("terrain_") {
                let name: String = line.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                if !crates.contains(&name) {
                    crates.push(name);
                }
            }
        }
        i += 1;
    }
    crates
}

/// A node binary older than the newest source, or missing.
#[derive(Debug, Clone, PartialEq)]
pub struct Stale {
    pub binary: PathBuf,
    /// The newest source file, which the binary predates (`None`: the binary is missing).
    pub newer_source: Option<PathBuf>,
}

impl std::fmt::Display for Stale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.newer_source {
            Some(src) => write!(f, "{} is older than {}", self.binary.display(), src.display()),
            None => write!(f, "{} is missing", self.binary.display()),
        }
    }
}

fn modified(p: &Path) -> Option<SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

/// The newest file under `dir` (or `dir` itself if it is a file), skipping `target` folders.
fn newest(dir: &Path) -> Option<(SystemTime, PathBuf)> {
    if dir.is_file() {
        return modified(dir).map(|t| (t, dir.to_path_buf()));
    }
    let mut best: Option<(SystemTime, PathBuf)> = None;
    for entry in std::fs::read_dir(dir).ok()?.flatten() {
        let path = entry.path();
        if path.file_name().is_some_and(|n| n == "target") {
            continue;
        }
        if let Some(found) = newest(&path) {
            if best.as_ref().is_none_or(|b| found.0 > b.0) {
                best = Some(found);
            }
        }
    }
    best
}

/// The node binaries (`rust/terrain_nodes/src/bin/*.rs`: the one `terrain_node`) whose `target/release` binary is missing or
/// older than the newest library source, build script or manifest of the crates they are built
/// from (see [`node_crates`]) under `root`; empty when every one is current.
pub fn stale_nodes(root: &Path) -> Vec<Stale> {
    // A crate's library and build script and manifest; its tests, benches and examples do not
    // go into the nodes (cargo does not relink them for those).
    let crate_parts = node_crates(root).into_iter().flat_map(|c| {
        let dir = root.join("rust").join(c);
        ["src", "build.rs", "Cargo.toml"].map(|part| dir.join(part))
    });
    let newest_source = crate_parts
        .chain(SHARED_SOURCES.iter().map(|s| root.join(s)))
        .filter_map(|d| newest(&d))
        .max_by(|a, b| a.0.cmp(&b.0));
    let Ok(bins) = std::fs::read_dir(root.join("rust/terrain_nodes/src/bin")) else { return Vec::new() };
    let mut stale: Vec<Stale> = bins
        .flatten()
        .filter_map(|e| e.path().file_stem().map(|s| s.to_string_lossy().into_owned()))
        .filter_map(|node| {
            let binary = root.join("target/release").join(&node);
            match (modified(&binary), &newest_source) {
                (None, _) => Some(Stale { binary, newer_source: None }),
                (Some(built), Some((changed, src))) if built < *changed => {
                    Some(Stale { binary, newer_source: Some(src.clone()) })
                }
                _ => None,
            }
        })
        .collect();
    stale.sort_by(|a, b| a.binary.cmp(&b.binary));
    stale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_binary_older_than_a_source_is_stale() {
        let root = std::env::temp_dir().join(format!("terrain_freshness_{}", std::process::id()));
        let bin_dir = root.join("rust/terrain_nodes/src/bin");
        std::fs::create_dir_all(&bin_dir).unwrap();
        std::fs::create_dir_all(root.join("target/release")).unwrap();
        std::fs::write(root.join("rust/terrain_nodes/Cargo.toml"), "[dependencies]\nterrain_core.workspace = true\n")
            .unwrap();
        std::fs::create_dir_all(root.join("rust/terrain_core/src")).unwrap();
        std::fs::write(root.join("rust/terrain_core/Cargo.toml"), "[dev-dependencies]\nterrain_sim.workspace = true\n")
            .unwrap();
        std::fs::write(root.join("rust/terrain_core/src/lib.rs"), "").unwrap();
        std::fs::write(bin_dir.join("node_a.rs"), "fn main() {}").unwrap();
        std::fs::write(bin_dir.join("node_b.rs"), "fn main() {}").unwrap();
        let past = SystemTime::now() - std::time::Duration::from_secs(3600);
        // node_a built before the sources were last touched, node_b after; node_c's source has
        // no binary at all.
        let a = root.join("target/release/node_a");
        std::fs::write(&a, "").unwrap();
        std::fs::File::options().write(true).open(&a).unwrap().set_modified(past).unwrap();
        std::fs::write(bin_dir.join("node_c.rs"), "fn main() {}").unwrap();
        std::fs::write(root.join("target/release/node_b"), "").unwrap();
        // A crate the nodes are not built from (a dev-dependency's), and a bench of one they
        // are, changed after: no matter.
        std::fs::create_dir_all(root.join("rust/terrain_sim/src")).unwrap();
        std::fs::write(root.join("rust/terrain_sim/src/lib.rs"), "").unwrap();
        std::fs::create_dir_all(root.join("rust/terrain_core/benches")).unwrap();
        std::fs::write(root.join("rust/terrain_core/benches/b.rs"), "").unwrap();
        assert_eq!(node_crates(&root), ["terrain_nodes", "terrain_core"]);
        let stale = stale_nodes(&root);
        let names: Vec<String> =
            stale.iter().map(|s| s.binary.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["node_a", "node_c"], "{stale:?}");
        assert!(stale[0].to_string().contains("is older than"), "{}", stale[0]);
        assert!(stale[1].newer_source.is_none());
        std::fs::remove_dir_all(&root).ok();
    }
}

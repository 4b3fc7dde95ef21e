//! Every parameter a node reads is documented in its section of the nodes page (`docs/nodes.md`),
//! and nothing is documented there as a parameter that the node does not read: the docs and the
//! code cannot drift. The names come from the nodes' own readers, run on an empty parameter set.

use std::collections::{BTreeSet, HashMap};
use terrain_nodes::{
    stereo_ground, stereo_monitor, terrain_classifier, terrain_costmap, terrain_motor, terrain_perception,
    terrain_planner, terrain_stereo, terrain_teach,
};
use terrain_ros::params::{ParamValue, Params};

/// The `~name`s a reader asks for, from its echo ("~name = value (default): doc").
fn names(read: impl FnOnce(&mut Params)) -> BTreeSet<String> {
    let empty: HashMap<String, ParamValue> = HashMap::new();
    let mut p = Params::new(&empty);
    read(&mut p);
    let echo = p.finish().unwrap_or_else(|e| panic!("defaults must be valid: {e}"));
    echo.iter().map(|l| l.split_whitespace().next().unwrap().to_string()).collect()
}

/// The nodes page's section for `node`: from its `## \`node\`` heading to the next heading.
fn section(page: &str, node: &str) -> String {
    let start =
        page.find(&format!("\n## `{node}`")).unwrap_or_else(|| panic!("docs/nodes.md has no section for {node}"));
    let rest = &page[start + 4..];
    rest[..rest.find("\n#").unwrap_or(rest.len())].to_string()
}

/// The `~name`s a section's "param" rows document.
fn documented(section: &str) -> BTreeSet<String> {
    section
        .lines()
        .filter(|l| l.starts_with("| param"))
        .flat_map(|l| l.split('|').nth(2).unwrap_or("").split('`').map(str::to_string).collect::<Vec<_>>())
        .filter(|s| s.len() > 1 && s.starts_with('~') && s[1..].chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        .collect()
}

/// `docs/nodes.md`, the page that documents every node.
fn nodes_page() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/nodes.md")).unwrap()
}

#[test]
fn every_node_param_is_documented_on_the_nodes_page() {
    let page = nodes_page();
    let nodes: Vec<(&str, BTreeSet<String>)> = vec![
        (
            "terrain_stereo",
            names(|p| {
                terrain_stereo::StereoParams::read(p);
            }),
        ),
        (
            "stereo_monitor",
            names(|p| {
                stereo_monitor::MonitorParams::read(p);
            }),
        ),
        (
            "stereo_ground",
            names(|p| {
                stereo_ground::GroundNodeParams::read(p);
            }),
        ),
        ("terrain_classifier", names(|p| drop(terrain_classifier::ClassifierParams::read(p)))),
        ("terrain_costmap", names(|p| drop(terrain_costmap::CostmapParams::read(p)))),
        ("terrain_planner", names(|p| drop(terrain_planner::PlannerNodeParams::read(p)))),
        ("terrain_motor", names(|p| drop(terrain_motor::MotorParams::read(p)))),
        ("terrain_teach", names(|p| drop(terrain_teach::TeachParams::read(p)))),
        // Its stages' parameters are the nodes' above, under `~<stage>/`.
        ("terrain_perception", names(|p| drop(terrain_perception::read_camera(p)))),
    ];
    let mut problems = Vec::new();
    for (node, read) in &nodes {
        let doc = documented(&section(&page, node));
        for missing in read.difference(&doc) {
            problems.push(format!("{node} reads {missing}, which its nodes page section does not document"));
        }
        for extra in doc.difference(read) {
            problems.push(format!("{node}'s nodes page section documents {extra}, which the node does not read"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The topic names a node module declares (`pub const TOPIC_X: &str = "name";`, and those of
/// the shared modules it re-exports them from), read from its source: a new topic cannot be missed.
fn declared_topics(source: &str) -> BTreeSet<String> {
    let shared = [
        ("pub use crate::report::", include_str!("../src/report.rs")),
        ("pub use crate::move_base_action::", include_str!("../src/move_base_action.rs")),
    ];
    let mut text = source.to_string();
    for (marker, module) in shared {
        if source.contains(marker) {
            text.push_str(module);
        }
    }
    text.lines()
        .filter_map(|l| l.trim().strip_prefix("pub const TOPIC_"))
        .filter_map(|l| l.split('"').nth(1))
        .map(str::to_string)
        .collect()
}

/// The names in a section's rows of the given kind (`sub`, `pub`, `tune`).
fn rows(section: &str, kind: &str) -> BTreeSet<String> {
    section
        .lines()
        .filter(|l| l.starts_with(&format!("| {kind} ")))
        .flat_map(|l| {
            l.split('|').nth(2).unwrap_or("").split('`').skip(1).step_by(2).map(str::to_string).collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn every_node_topic_and_tunable_is_documented_on_the_nodes_page() {
    let page = nodes_page();
    let nodes: [(&str, &str, &[&str]); 8] = [
        ("terrain_stereo", include_str!("../src/terrain_stereo.rs"), &[]),
        ("stereo_monitor", include_str!("../src/stereo_monitor.rs"), &[]),
        ("stereo_ground", include_str!("../src/stereo_ground.rs"), &[]),
        ("terrain_classifier", include_str!("../src/terrain_classifier.rs"), terrain_classifier::TUNABLE),
        ("terrain_costmap", include_str!("../src/terrain_costmap.rs"), terrain_costmap::TUNABLE),
        ("terrain_planner", include_str!("../src/terrain_planner.rs"), &[]),
        ("terrain_motor", include_str!("../src/terrain_motor.rs"), terrain_motor::TUNABLE),
        ("terrain_teach", include_str!("../src/terrain_teach.rs"), &[]),
    ];
    let mut problems = Vec::new();
    for (node, source, tunable) in nodes {
        let s = section(&page, node);
        let documented: BTreeSet<String> = rows(&s, "sub").union(&rows(&s, "pub")).cloned().collect();
        let declared = declared_topics(source);
        for missing in declared.difference(&documented) {
            problems.push(format!("{node} uses topic {missing}, which its nodes page section does not list"));
        }
        for extra in documented.difference(&declared) {
            problems.push(format!("{node}'s nodes page section lists topic {extra}, which the node does not use"));
        }
        let tunable: BTreeSet<String> = tunable.iter().map(|t| format!("~{t}")).collect();
        if rows(&s, "tune") != tunable {
            problems
                .push(format!("{node}'s nodes page tune row says {:?}; the node tunes {tunable:?}", rows(&s, "tune")));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

//! Every parameter a node reads is documented in its section of the nodes page (`docs/nodes.md`),
//! and nothing is documented there as a parameter that the node does not read: the docs and the
//! code cannot drift. The names come from the nodes' own readers, run on an empty parameter set.

use std::collections::{BTreeSet, HashMap};
use terrain_nodes::node::Node;
use terrain_nodes::node_table::{self, Row, Visit};
use terrain_nodes::{terrain_perception, terrain_teach};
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

/// What a node says of itself: its name, the `~name`s it reads, what it tunes, and its module's
/// source (`src/<name>.rs`) for its topics.
struct Declared {
    name: &'static str,
    params: BTreeSet<String>,
    tunable: Vec<&'static str>,
    source: String,
}

fn declared<N: Node>() -> Declared {
    let source = std::fs::read_to_string(format!("{}/src/{}.rs", env!("CARGO_MANIFEST_DIR"), N::NAME))
        .unwrap_or_else(|e| panic!("{}'s module is src/{}.rs: {e}", N::NAME, N::NAME));
    Declared { name: N::NAME, params: names(|p| drop(N::read(p))), tunable: N::tunable(), source }
}

/// Every node of the graph's table, then the teaching page's.
fn every_node() -> Vec<Declared> {
    struct All(Vec<Declared>);
    impl Visit for All {
        fn node<N: Node>(&mut self, _: Row) {
            self.0.push(declared::<N>());
        }
    }
    let mut all = All(Vec::new());
    node_table::graph(&mut all);
    all.0.push(declared::<terrain_teach::TerrainTeach>());
    all.0
}

#[test]
fn every_node_param_is_documented_on_the_nodes_page() {
    let page = nodes_page();
    let mut nodes: Vec<(&str, BTreeSet<String>)> = every_node().into_iter().map(|d| (d.name, d.params)).collect();
    // Its stages' parameters are the nodes' above, under `~<stage>/`.
    nodes.push(("terrain_perception", names(|p| drop(terrain_perception::read_camera(p)))));
    assert!(nodes.len() >= 9, "the table lost its nodes: {:?}", nodes.iter().map(|n| n.0).collect::<Vec<_>>());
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
    let mut problems = Vec::new();
    for Declared { name: node, source, tunable, .. } in every_node() {
        let s = section(&page, node);
        let documented: BTreeSet<String> = rows(&s, "sub").union(&rows(&s, "pub")).cloned().collect();
        let declared = declared_topics(&source);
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

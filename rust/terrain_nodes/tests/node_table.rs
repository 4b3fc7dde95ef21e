//! The graph's one table of nodes (`terrain_nodes::node_table`) and `launch/graph.launch` say
//! the same: the separate graph's terrain_nav nodes are the table's, in its order, each in the
//! table's namespace with the table's remaps (the one process starts its stages from the table,
//! so the two graphs cannot drift); and the one binary runs each node as the program it is
//! called as, and lists them for catkin to link.

use std::collections::BTreeSet;
use terrain_nodes::node_table::{rows, Namespace, Row};

fn root(rel: &str) -> String {
    std::fs::read_to_string(format!("{}/../../{rel}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// A `<node pkg="terrain_nav">` of the separate graph: its name, the `ns` of its group, remaps.
#[derive(Debug, PartialEq)]
struct LaunchNode {
    name: String,
    namespace: Namespace,
    remaps: BTreeSet<(String, String)>,
}

fn attribute(tag: &str, name: &str) -> Option<String> {
    let marker = format!(" {name}=\"");
    let at = tag.find(&marker)? + marker.len();
    Some(tag[at..].split('"').next()?.to_string())
}

/// The terrain_nav nodes inside `<group unless="$(arg one_process)">`, in file order.
fn separate_graph(launch: &str) -> Vec<LaunchNode> {
    let start = launch.find("<group unless=\"$(arg one_process)\">").expect("the separate graph's group");
    let mut nodes: Vec<LaunchNode> = Vec::new();
    let mut namespaces: Vec<Namespace> = Vec::new();
    let mut depth = 0;
    for piece in launch[start..].split('<').skip(1) {
        let tag = piece.split('>').next().unwrap_or("");
        if tag.starts_with("group") {
            depth += 1;
            let ns = attribute(tag, "ns");
            namespaces.push(if ns.as_deref() == Some("$(arg camera)") { Namespace::Camera } else { Namespace::Root });
        } else if tag.starts_with("/group") {
            depth -= 1;
            namespaces.pop();
            if depth == 0 {
                break;
            }
        } else if tag.starts_with("node ") && attribute(tag, "pkg").as_deref() == Some("terrain_nav") {
            let namespace = if namespaces.contains(&Namespace::Camera) { Namespace::Camera } else { Namespace::Root };
            nodes.push(LaunchNode { name: attribute(tag, "name").unwrap(), namespace, remaps: BTreeSet::new() });
        } else if tag.starts_with("remap ") {
            let node = nodes.last_mut().expect("a remap inside a node");
            node.remaps.insert((attribute(tag, "from").unwrap(), attribute(tag, "to").unwrap()));
        }
    }
    nodes
}

fn as_launch(row: &Row) -> LaunchNode {
    LaunchNode {
        name: row.name.to_string(),
        namespace: row.namespace,
        remaps: row.remaps.iter().map(|(f, t)| (f.to_string(), t.to_string())).collect(),
    }
}

#[test]
fn graph_launch_is_the_node_table() {
    let launch = separate_graph(&root("launch/graph.launch"));
    let table: Vec<LaunchNode> = rows().iter().map(as_launch).collect();
    assert_eq!(launch, table, "launch/graph.launch's separate graph and terrain_nodes::node_table::graph differ");
    // The check sees a remap that differs.
    let mut edited = root("launch/graph.launch");
    edited = edited.replacen("to=\"/terrain_costmap/costmap\"", "to=\"/elsewhere\"", 1);
    assert_ne!(separate_graph(&edited), table);
}

/// The one binary (built for this test by cargo) run as `name`, with `args`.
fn run_as(name: &str, args: &[&str]) -> std::process::Output {
    let dir = std::env::temp_dir().join(format!("terrain_programs_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join(name);
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_terrain_node"), &link).unwrap();
    let out = std::process::Command::new(&link).args(args).output().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    out
}

#[test]
fn the_one_binary_lists_every_program_and_catkin_links_them() {
    let programs: Vec<&str> = terrain_nodes::node_table::programs().iter().map(|p| p.name).collect();
    // Every node of the table is a program, each name once.
    for row in rows() {
        assert!(programs.contains(&row.name), "{} of the table is no program", row.name);
    }
    assert_eq!(programs.iter().collect::<BTreeSet<_>>().len(), programs.len(), "a program name twice: {programs:?}");
    for other in ["terrain_perception", "terrain_teach", "push_model"] {
        assert!(programs.contains(&other), "{other} is no program");
    }
    // A program runs as its module's name; the nodes among them say the same name.
    assert_eq!(terrain_nodes::terrain_perception::NODE, "terrain_perception");
    assert_eq!(<terrain_nodes::terrain_teach::TerrainTeach as terrain_nodes::node::Node>::NAME, "terrain_teach");
    // What catkin links is what the binary lists.
    let out = run_as("terrain_node", &["--list"]);
    assert!(out.status.success(), "terrain_node --list: {out:?}");
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().collect::<Vec<_>>(), programs);
    let cmake = root("catkin_ws/src/terrain_nav/CMakeLists.txt");
    assert!(cmake.contains("link_programs.cmake"), "CMakeLists.txt no longer links the programs");
    assert!(root("catkin_ws/src/terrain_nav/link_programs.cmake").contains("--list"));
    assert!(root("rust/terrain_nodes/Cargo.toml").contains("name = \"terrain_node\""));
    // Called by a name that is no program (a link left from a removed node), it says so.
    let out = run_as("terrain_gone", &[]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{said}");
    assert!(said.contains("\"terrain_gone\"") && said.contains("terrain_costmap"), "{said}");
}

#[test]
fn every_cost_layer_is_offered_where_users_choose_layers() {
    let docs = root("docs/nodes.md");
    let row = docs.lines().find(|l| l.starts_with("| param | `~layers`")).expect("the ~layers row");
    for layer in terrain_map::layers::REGISTRY {
        let name = layer.name();
        assert!(row.contains(&format!("`{name}`")), "docs/nodes.md's ~layers row does not offer {name}: {row}");
    }
    // The launch argument points there rather than keeping a list of its own to go stale.
    let launch = root("launch/graph.launch");
    let arg = launch.lines().find(|l| l.contains("<arg name=\"costmap_layers\"")).expect("the costmap_layers argument");
    assert!(arg.contains("docs/nodes.md"), "graph.launch's costmap_layers doc should point at docs/nodes.md: {arg}");
}

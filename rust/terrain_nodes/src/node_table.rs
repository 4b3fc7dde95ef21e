//! The graph's one table of nodes ([`graph`], written as `graph_nodes!` in `lib.rs`): each line
//! a node of `launch/graph.launch`, in graph order, with where its names resolve and its remaps
//! as the launch file writes them.
//! The one process (`terrain_perception`) and the offline run start their stages from it
//! (`crate::pipeline`), the one binary runs each as the program it is called as
//! ([`programs`], [`program_main`]), and `tests/node_table.rs` holds `graph.launch` to it, so a
//! new node is its own module (implementing [`Node`]) and one line of that table.

use crate::node::Node;

/// Where a node's relative names resolve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Namespace {
    /// The root namespace (`labelled_cloud` is `/labelled_cloud` unless remapped).
    Root,
    /// The camera's (`<group ns="$(arg camera)">`: `left/image_raw` is `/stereo/left/image_raw`).
    Camera,
}

/// A remap target's placeholder for the camera's namespace (`/stereo`).
pub const CAMERA_ARG: &str = "$(arg camera)";
/// A remap target's placeholder for the base's Twist input. In the one process it stays
/// `/cmd_vel`: the process's own `<remap from="/cmd_vel">` in `graph.launch` moves it.
pub const CMD_VEL_ARG: &str = "$(arg cmd_vel)";

/// One line of the table.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub name: &'static str,
    pub namespace: Namespace,
    /// (from, to) as `<remap>` writes them, with [`CAMERA_ARG`] and [`CMD_VEL_ARG`] in targets.
    pub remaps: &'static [(&'static str, &'static str)],
    /// [`Node::tunable`].
    pub tunable: fn() -> Vec<&'static str>,
}

impl Row {
    fn of<N: Node>(namespace: Namespace, remaps: &'static [(&'static str, &'static str)]) -> Row {
        Row { name: N::NAME, namespace, remaps, tunable: N::tunable }
    }

    /// The node's global name for a camera in `camera` (`/stereo`).
    pub fn global_name(&self, camera: &str) -> String {
        match self.namespace {
            Namespace::Root => format!("/{}", self.name),
            Namespace::Camera => format!("{camera}/{}", self.name),
        }
    }

    /// Its remaps with the placeholders filled in, for the one process.
    pub fn remaps_for(&self, camera: &str) -> Vec<(&'static str, String)> {
        self.remaps
            .iter()
            .map(|(from, to)| (*from, to.replace(CAMERA_ARG, camera).replace(CMD_VEL_ARG, "/cmd_vel")))
            .collect()
    }
}

/// What walks the table: each node's type with its line.
pub trait Visit {
    fn node<N: Node>(&mut self, row: Row);
}

/// The graph, in order (a frame flows down it): the lines of `graph_nodes!` in `lib.rs`.
pub fn graph(v: &mut impl Visit) {
    crate::graph_lines(v);
}

/// Declares the graph's nodes, once, in `lib.rs`: each line `module::Type, Namespace, [remaps];`
/// is a node's module (`pub mod module;`: `src/module.rs`, or a folder) and its line of
/// [`graph`], in graph order, with its remaps as `graph.launch` writes them. A new node is its
/// module's file and one line there.
macro_rules! graph_nodes {
    ($($module:ident :: $node:ident, $namespace:ident, [$(($from:literal, $to:literal)),* $(,)?];)*) => {
        $(pub mod $module;)*

        /// The lines of [`node_table::graph`](crate::node_table::graph), in order.
        fn graph_lines(v: &mut impl $crate::node_table::Visit) {
            $($crate::node_table::line::<$module::$node>(
                v,
                $crate::node_table::Namespace::$namespace,
                &[$(($from, $to)),*],
            );)*
        }
    };
}

pub(crate) fn line<N: Node>(v: &mut impl Visit, namespace: Namespace, remaps: &'static [(&'static str, &'static str)]) {
    v.node::<N>(Row::of::<N>(namespace, remaps));
}

/// The table's lines.
pub fn rows() -> Vec<Row> {
    struct Rows(Vec<Row>);
    impl Visit for Rows {
        fn node<N: Node>(&mut self, row: Row) {
            self.0.push(row);
        }
    }
    let mut r = Rows(Vec::new());
    graph(&mut r);
    r.0
}

/// The nodes' names, in graph order.
pub fn names() -> Vec<&'static str> {
    rows().iter().map(|r| r.name).collect()
}

/// A program of the one binary (`src/bin/terrain_node.rs`): the name it runs as
/// (`rosrun terrain_nav <name>`, a launch file's `type`) and its `main`.
#[derive(Debug, Clone, Copy)]
pub struct Program {
    pub name: &'static str,
    pub main: fn(),
}

/// The binary's own name: called as that, it lists its programs (`--list`).
pub const BINARY: &str = "terrain_node";

/// Declares the programs besides the graph's nodes, once, in `lib.rs`: each is a module (its
/// file) with a `pub fn main()`, run as the module's name, so a new one is its file and one name
/// there.
macro_rules! other_programs {
    ($($module:ident),* $(,)?) => {
        $(pub mod $module;)*

        /// The programs besides the graph's nodes, by their modules' names.
        const OTHER_PROGRAMS: &[$crate::node_table::Program] =
            &[$($crate::node_table::Program { name: stringify!($module), main: $module::main }),*];
    };
}

/// Every program: each node of [`graph`] (run by `run::node_main`), then the others.
pub fn programs() -> Vec<Program> {
    struct Mains(Vec<Program>);
    impl Visit for Mains {
        fn node<N: Node>(&mut self, row: Row) {
            self.0.push(Program { name: row.name, main: crate::run::node_main::<N> });
        }
    }
    let mut m = Mains(Vec::new());
    graph(&mut m);
    m.0.extend_from_slice(crate::OTHER_PROGRAMS);
    m.0
}

/// The one binary's `main`: runs the program named by the file it was called as (a link's
/// name); called as [`BINARY`] itself, `--list` prints every program's name, a line each (what
/// catkin links), and anything else says how to call it and exits 2.
pub fn program_main() {
    let called = std::env::args_os()
        .next()
        .and_then(|a| std::path::Path::new(&a).file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_default();
    let all = programs();
    if let Some(program) = all.iter().find(|p| p.name == called) {
        return (program.main)();
    }
    let names: Vec<&str> = all.iter().map(|p| p.name).collect();
    if called == BINARY && std::env::args().nth(1).as_deref() == Some("--list") {
        println!("{}", names.join("\n"));
        return;
    }
    eprintln!(
        "{BINARY}: called as {called:?}, which is none of its programs ({}). Run one by its name \
         (`rosrun terrain_nav terrain_motor`: catkin links each name to this binary), or \
         `{BINARY} --list`.",
        names.join(", ")
    );
    std::process::exit(2);
}

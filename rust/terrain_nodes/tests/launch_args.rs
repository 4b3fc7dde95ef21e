//! Every argument `graph.launch` documents reaches the graph from each launch file that wraps
//! it: declared there (so `roslaunch terrain_nav replay.launch camera_pitch_deg:=0` is not
//! ignored without a word) and passed on in its `<include>`.

use std::collections::BTreeSet;

fn launch(name: &str) -> String {
    let path = format!("{}/../../launch/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The `name` attribute of every `<arg ...>` element in `xml` that carries `attr` (`default`
/// for declarations, `value` for what an include passes on).
fn args_with(xml: &str, attr: &str) -> BTreeSet<String> {
    xml.split("<arg ")
        .skip(1)
        .filter_map(|element| {
            let element = &element[..element.find("/>")?];
            if !element.contains(&format!(" {attr}=\"")) {
                return None;
            }
            let name = element.split("name=\"").nth(1)?;
            Some(name[..name.find('"')?].to_string())
        })
        .collect()
}

fn include_of_graph(xml: &str) -> &str {
    let start = xml.find("launch/graph.launch\">").expect("includes graph.launch");
    let end = start + xml[start..].find("</include>").expect("include closed");
    &xml[start..end]
}

#[test]
fn every_graph_argument_is_declared_and_forwarded_by_each_wrapper() {
    let graph = args_with(&launch("graph.launch"), "default");
    assert!(graph.len() >= 20 && graph.contains("camera_pitch_deg") && graph.contains("stereo_algorithm"), "{graph:?}");
    let mut problems = Vec::new();
    for wrapper in ["replay.launch", "robot.launch"] {
        let xml = launch(wrapper);
        let declared = args_with(&xml, "default");
        let forwarded = args_with(include_of_graph(&xml), "value");
        for arg in &graph {
            if !declared.contains(arg) {
                problems.push(format!("{wrapper} does not declare graph.launch's {arg}"));
            }
            if !forwarded.contains(arg) {
                problems.push(format!("{wrapper} does not pass graph.launch's {arg} on"));
            }
        }
        for arg in forwarded.difference(&graph) {
            problems.push(format!("{wrapper} passes {arg}, which graph.launch does not declare"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_parser_sees_a_missing_forward() {
    // The same check on a wrapper that forgets one: it must be caught.
    let xml = r#"<arg name="a" default="1"/><arg name="b" default="2"/>
        <include file="$(find terrain_nav)/launch/graph.launch"><arg name="a" value="$(arg a)"/></include>"#;
    assert_eq!(args_with(xml, "default"), BTreeSet::from(["a".to_string(), "b".to_string()]));
    assert_eq!(args_with(include_of_graph(xml), "value"), BTreeSet::from(["a".to_string()]));
}

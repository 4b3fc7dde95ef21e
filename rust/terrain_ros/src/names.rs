//! ROS 1 name resolution for several nodes sharing one bus in one process: each node's logic
//! keeps the names it declares (`~costmap`, `labelled_cloud`, `/tf`) and [`Named`] resolves
//! them as roslaunch would for a node of that name with those remaps: a remapped name becomes
//! its target, `~x` becomes `<node>/x`, a relative `x` becomes `<namespace>/x` (`/x` for a node
//! in the root namespace), and a global name stays as it is.

use crate::bus::{Bus, BusError, Level, Publisher, Subscription};
use rosrust::Message;
use std::sync::Arc;

/// A bus as one node of a process sees it.
#[derive(Clone)]
pub struct Named<B> {
    bus: B,
    node: String,
    remaps: Arc<Vec<(String, String)>>,
}

impl<B: Bus> Named<B> {
    /// `node`: the node's global name (`/terrain_costmap`); `remaps`: (from, to) as `<remap>`.
    pub fn new(bus: B, node: &str, remaps: &[(&str, &str)]) -> Self {
        let remaps = remaps.iter().map(|(f, t)| (f.to_string(), t.to_string())).collect();
        Named { bus, node: node.to_string(), remaps: Arc::new(remaps) }
    }

    /// The global name `name` refers to for this node.
    pub fn resolve(&self, name: &str) -> String {
        if let Some((_, to)) = self.remaps.iter().find(|(from, _)| from == name) {
            return to.clone();
        }
        if let Some(private) = name.strip_prefix('~') {
            return format!("{}/{private}", self.node);
        }
        if name.starts_with('/') {
            return name.to_string();
        }
        // A relative name lives in the node's namespace: `/stereo/terrain_stereo` reads
        // `left/image_raw` as `/stereo/left/image_raw`, a node in the root as `/left/image_raw`.
        let namespace = &self.node[..self.node.rfind('/').unwrap_or(0)];
        format!("{namespace}/{name}")
    }
}

impl<B: Bus> Bus for Named<B> {
    fn publisher<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        latched: bool,
    ) -> Result<Box<dyn Publisher<T>>, BusError> {
        self.bus.publisher(&self.resolve(topic), queue, latched)
    }
    fn subscribe<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        callback: impl FnMut(T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        self.bus.subscribe(&self.resolve(topic), queue, callback)
    }
    fn subscribe_ref<T: Message>(
        &self,
        topic: &str,
        queue: usize,
        callback: impl FnMut(&T) + Send + 'static,
    ) -> Result<Subscription, BusError> {
        self.bus.subscribe_ref(&self.resolve(topic), queue, callback)
    }
    fn log(&self, level: Level, text: &str) {
        self.bus.log(level, &format!("[{}] {text}", self.node))
    }
    fn now(&self) -> rosrust::Time {
        self.bus.now()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::std_msgs::String as RosString;
    use crate::MemoryBus;

    #[test]
    fn names_resolve_as_roslaunch_does() {
        let bus = MemoryBus::new();
        let costmap =
            Named::new(bus.clone(), "/terrain_costmap", &[("labelled_cloud", "/stereo_ground/labelled_cloud")]);
        assert_eq!(costmap.resolve("~costmap"), "/terrain_costmap/costmap");
        assert_eq!(costmap.resolve("labelled_cloud"), "/stereo_ground/labelled_cloud");
        assert_eq!(costmap.resolve("camera_info"), "/camera_info");
        assert_eq!(costmap.resolve("/tf"), "/tf");
        // A node in the camera's namespace (`<group ns="stereo">`) reads its relative names there.
        let stereo = Named::new(bus.clone(), "/stereo/terrain_stereo", &[]);
        assert_eq!(stereo.resolve("left/image_raw"), "/stereo/left/image_raw");
        assert_eq!(stereo.resolve("~status"), "/stereo/terrain_stereo/status");
        assert_eq!(stereo.resolve("/diagnostics"), "/diagnostics");
        // One node's private output is another's remapped input.
        let ground = Named::new(bus.clone(), "/stereo_ground", &[]);
        let out = ground.publisher::<RosString>("~labelled_cloud", 1, false).unwrap();
        let got = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let g = got.clone();
        let _s = costmap.subscribe("labelled_cloud", 1, move |m: RosString| g.lock().unwrap().push(m.data)).unwrap();
        out.publish(RosString { data: "cloud".into() }).unwrap();
        bus.spin();
        assert_eq!(*got.lock().unwrap(), ["cloud"]);
        costmap.log(Level::Info, "hello");
        assert_eq!(bus.logs().last().unwrap().1, "[/terrain_costmap] hello");
    }
}

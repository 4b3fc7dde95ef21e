//! Point clouds as the algorithms see them: finite points only, in one frame, optionally
//! remembering the image pixel each point came from (organized clouds from stereo).

/// A 3D point [m].
pub type Point3f = nalgebra::Point3<f32>;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Frame the coordinates are in (e.g. the left camera's optical frame).
    pub frame_id: String,
    pub points: Vec<Point3f>,
    /// For organized clouds: `pixel[i]` is the (column, row) point `i` came from.
    pub pixel: Option<Vec<(u32, u32)>>,
    /// Organized width x height of the source, when it had one.
    pub organized: Option<(u32, u32)>,
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

//! Reading `.pcd` files (PCL's own reader, every encoding including `binary_compressed`).

use crate::bridge::ffi;
use std::path::Path;
use terrain_core::{Point3f, PointCloud};

/// A loaded PCD: the organized size, and per point x, y, z (NaN where missing) and colour.
pub struct Pcd {
    pub width: u32,
    pub height: u32,
    pub xyz: Vec<f32>,
    pub rgb: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PcdError(String);

impl Pcd {
    pub fn load(path: &Path) -> Result<Pcd, PcdError> {
        let p = path.to_str().ok_or_else(|| PcdError(format!("non-UTF-8 path {}", path.display())))?;
        let c = ffi::load_pcd(p).map_err(|e| PcdError(e.what().to_string()))?;
        Ok(Pcd { width: c.width, height: c.height, xyz: c.xyz, rgb: c.rgb })
    }

    /// The finite points, with their pixels when the file is organized.
    pub fn cloud(&self) -> PointCloud {
        let organized = self.height > 1;
        let mut cloud = PointCloud {
            organized: organized.then_some((self.width, self.height)),
            pixel: organized.then(Vec::new),
            ..Default::default()
        };
        for (i, p) in self.xyz.chunks_exact(3).enumerate() {
            if p.iter().all(|v| v.is_finite()) {
                cloud.points.push(Point3f::new(p[0], p[1], p[2]));
                if let Some(px) = cloud.pixel.as_mut() {
                    px.push(((i as u32) % self.width, (i as u32) / self.width));
                }
            }
        }
        cloud
    }
}

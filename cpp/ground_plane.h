// Ground plane fitting and point-cloud I/O for terrain_nav, on PCL. Bound to Rust through cxx by
// rust/terrain_geometry/src/bridge.rs; the shared structs are defined there.
#pragma once
#include <cstdint>
#include "rust/cxx.h"

namespace terrain {
struct HoughParams;
struct PlaneFit;
struct PcdCloud;

// Ground plane by a 3D Hough transform: voxel-grid downsampling, voting over a ball-accumulator
// cap of normals around the expected ground normal (coarse, then fine), least-squares refinement.
// `xyz` is x0 y0 z0 x1 ...; non-finite points are skipped.
PlaneFit hough_ground_plane(rust::Slice<const float> xyz, const HoughParams &params);

// The reference: PCL's SACSegmentation (RANSAC, SACMODEL_PERPENDICULAR_PLANE) on the same voxel
// grid and orientation cap, refined by PCL's own least squares on its inliers.
PlaneFit ransac_ground_plane(rust::Slice<const float> xyz, const HoughParams &params, int32_t max_iterations);

// Loads a .pcd file (any PCL encoding, binary_compressed included) with pcl::io.
PcdCloud load_pcd(rust::Str path);
}  // namespace terrain

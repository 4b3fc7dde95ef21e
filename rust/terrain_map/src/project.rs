//! Putting what the camera saw onto the map: stereo points (camera frame) and classifier labels
//! (pixels, projected onto the fitted ground plane through the camera model) into odom cells.

use crate::fusion::ClassifierVote;
use crate::rolling_grid::RollingGrid;
use nalgebra::{Isometry3, Point3, Vector3};
use terrain_core::PinholeCamera;

/// Adds the stereo points (camera frame) within `max_range_m` of the camera, with their
/// heights above the ground; gives how many that was.
pub fn add_stereo_points(
    grid: &mut RollingGrid,
    odom_from_camera: &Isometry3<f64>,
    points: &[Point3<f32>],
    heights: &[f32],
    max_range_m: f64,
) -> usize {
    // The rotation as a matrix once: a matrix-vector product per point instead of a
    // quaternion rotation.
    let (r, t) = (odom_from_camera.rotation.to_rotation_matrix(), odom_from_camera.translation.vector);
    let range2 = (max_range_m * max_range_m) as f32;
    let n = points.len().min(heights.len());
    let (mut mapped, mut done) = (0, 0);
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        done = n / 4 * 4;
        let place = Place::new(odom_from_camera, grid.geometry);
        for (p, h) in points[..done].chunks_exact(4).zip(heights[..done].chunks_exact(4)) {
            let near: [bool; 4] = std::array::from_fn(|k| p[k].coords.norm_squared() <= range2);
            if !near.contains(&true) {
                continue;
            }
            // SAFETY: the CPU has AVX, checked above.
            let (cells, ranges, _) = unsafe { place.four(p) };
            for k in (0..4).filter(|&k| near[k]) {
                if let Some(i) = cells[k] {
                    grid.add_stereo_at(i, h[k], ranges[k]);
                }
                mapped += 1;
            }
        }
    }
    for (p, &h) in points[done..n].iter().zip(&heights[done..n]).filter(|(p, _)| p.coords.norm_squared() <= range2) {
        let c = p.coords.cast::<f64>();
        let w = r * c + t;
        grid.add_stereo(w.x, w.y, h, c.norm());
        mapped += 1;
    }
    mapped
}

/// Camera points to odom cells, four at a time in AVX lanes: the operations of the scalar
/// loop of [`add_stereo_points`] (the matrix-vector product summed along each row, the norm,
/// [`terrain_core::grid_geometry::GridGeometry::cell_of`]) in the same order, so the same cells and
/// ranges to the bit.
#[cfg(target_arch = "x86_64")]
struct Place {
    /// odom_from_camera's rotation, row-major, and translation.
    m: [[f64; 3]; 3],
    t: [f64; 3],
    geometry: terrain_core::grid_geometry::GridGeometry,
}

#[cfg(target_arch = "x86_64")]
impl Place {
    fn new(odom_from_camera: &Isometry3<f64>, geometry: terrain_core::grid_geometry::GridGeometry) -> Place {
        let (r, t) = (odom_from_camera.rotation.to_rotation_matrix(), odom_from_camera.translation.vector);
        Place { m: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])), t: [t.x, t.y, t.z], geometry }
    }

    /// The cells (if inside the map), ranges [m] and odom (x, y) [m] of four camera points.
    #[target_feature(enable = "avx")]
    unsafe fn four(&self, p: &[Point3<f32>]) -> ([Option<usize>; 4], [f64; 4], [[f64; 4]; 2]) {
        use std::arch::x86_64::*;
        let lanes = |f: fn(&Point3<f32>) -> f32| {
            _mm256_setr_pd(f(&p[0]) as f64, f(&p[1]) as f64, f(&p[2]) as f64, f(&p[3]) as f64)
        };
        let c = [lanes(|p| p.x), lanes(|p| p.y), lanes(|p| p.z)];
        let (add, mul, set) = (_mm256_add_pd, _mm256_mul_pd, _mm256_set1_pd);
        let row = |i: usize| {
            let m = &self.m[i];
            add(add(add(mul(set(m[0]), c[0]), mul(set(m[1]), c[1])), mul(set(m[2]), c[2])), set(self.t[i]))
        };
        let range = _mm256_sqrt_pd(add(add(mul(c[0], c[0]), mul(c[1], c[1])), mul(c[2], c[2])));
        let g = &self.geometry;
        let res = set(g.resolution_m);
        let (x, y) = (row(0), row(1));
        let gx = _mm256_div_pd(_mm256_sub_pd(x, set(g.origin_x_m)), res);
        let gy = _mm256_div_pd(_mm256_sub_pd(y, set(g.origin_y_m)), res);
        let zero = _mm256_setzero_pd();
        let inside = _mm256_and_pd(
            _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(gx, zero), _mm256_cmp_pd::<_CMP_GE_OQ>(gy, zero)),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_LT_OQ>(gx, set(g.width as f64)),
                _mm256_cmp_pd::<_CMP_LT_OQ>(gy, set(g.height as f64)),
            ),
        );
        let mask = _mm256_movemask_pd(inside);
        let (mut cols, mut rows, mut ranges, mut odom) = ([0i32; 4], [0i32; 4], [0.0f64; 4], [[0.0f64; 4]; 2]);
        // SAFETY: four i32 and four f64 stored into arrays of four.
        unsafe {
            _mm_storeu_si128(cols.as_mut_ptr().cast(), _mm256_cvttpd_epi32(gx));
            _mm_storeu_si128(rows.as_mut_ptr().cast(), _mm256_cvttpd_epi32(gy));
            _mm256_storeu_pd(ranges.as_mut_ptr(), range);
            _mm256_storeu_pd(odom[0].as_mut_ptr(), x);
            _mm256_storeu_pd(odom[1].as_mut_ptr(), y);
        }
        let cells =
            std::array::from_fn(|k| (mask & (1 << k) != 0).then(|| rows[k] as usize * g.width + cols[k] as usize));
        (cells, ranges, odom)
    }
}

/// Where each pixel's vote goes: to its stereo point where stereo has a depth for it (a raised
/// surface such as tall grass then lands where it stands), else onto the fitted ground plane
/// (camera frame: n·p + d = 0, n up) through the camera model — textureless ground, and terrain
/// beyond stereo range.
pub struct Placement<'a> {
    pub camera: &'a PinholeCamera,
    pub ground_normal: Vector3<f64>,
    pub ground_d: f64,
    /// Optical-axis depth per pixel [m] (NaN where stereo has none), if any.
    pub depth_m: Option<&'a [f32]>,
}

/// Adds the classifier's votes, `vote(u, v)` giving a pixel's (`None` to skip it), out to
/// `max_range_m` from the camera, in two passes:
/// 1. every `step`-th pixel that stereo has a depth for, at its stereo point;
/// 2. every map cell whose ground-plane point the camera sees, through the pixel it projects
///    to — unless stereo saw something nearer along that pixel (a raised surface, placed by
///    pass 1). Going from cells to pixels leaves no gaps far away, where one pixel row covers
///    many cells of ground.
pub fn add_classifier_votes(
    grid: &mut RollingGrid,
    odom_from_camera: &Isometry3<f64>,
    place: &Placement,
    step: usize,
    max_range_m: f64,
    mut vote: impl FnMut(usize, usize) -> Option<ClassifierVote>,
) {
    let camera = place.camera;
    let (w, h) = (camera.width as usize, camera.height as usize);
    let depth_at = |u: usize, v: usize| place.depth_m.map(|d| d[v * w + u]).filter(|z| z.is_finite() && *z > 0.0);
    for v in (0..h).step_by(step.max(1)) {
        for u in (0..w).step_by(step.max(1)) {
            let Some(z) = depth_at(u, v) else { continue };
            let p = camera.ray(u as f64, v as f64) * z as f64;
            if p.norm() <= max_range_m {
                if let Some(vt) = vote(u, v) {
                    let o = odom_from_camera * Point3::from(p);
                    grid.add_vote(o.x, o.y, vt, p.norm());
                }
            }
        }
    }
    // The ground plane in odom: n·p + d = 0.
    let n = odom_from_camera.rotation * place.ground_normal;
    let d = place.ground_d - n.dot(&odom_from_camera.translation.vector);
    if n.z.abs() < 1e-3 {
        return; // a vertical "ground": nothing to put on the map
    }
    // A cell centre's ground point (x, y, z(x, y)) is affine in (x, y), and so is its camera
    // point: p = base + x·ex + y·ey, a few adds a cell instead of a transform.
    let camera_from_odom = odom_from_camera.inverse();
    let r = camera_from_odom.rotation.to_rotation_matrix();
    let base = r * Vector3::new(0.0, 0.0, -d / n.z) + camera_from_odom.translation.vector;
    let (ex, ey) = (r * Vector3::new(1.0, 0.0, -n.x / n.z), r * Vector3::new(0.0, 1.0, -n.y / n.z));
    let g = grid.geometry;
    let (cx, cy) = (odom_from_camera.translation.x, odom_from_camera.translation.y);
    let range2 = max_range_m * max_range_m;
    // A row's cells in range, with their ground points (camera frame), projected together.
    let (mut cols, mut points) = (Vec::with_capacity(g.width), Vec::with_capacity(g.width));
    for row in 0..g.height {
        let (_, y) = g.centre_at(0, row);
        if (y - cy).abs() > max_range_m {
            continue;
        }
        let along = base + y * ey;
        cols.clear();
        points.clear();
        for col in 0..g.width {
            let (x, _) = g.centre_at(col, row);
            if (x - cx).powi(2) + (y - cy).powi(2) > range2 {
                continue;
            }
            let p = Point3::from(along + x * ex);
            if p.coords.norm_squared() <= range2 {
                cols.push(col);
                points.push(p);
            }
        }
        camera.pixels_of(&points, |k, u, v| {
            let p = &points[k];
            if depth_at(u, v).is_some_and(|s| (s as f64) < 0.95 * p.z) {
                return; // something stands in front of this ground
            }
            if let Some(vt) = vote(u, v) {
                grid.add_vote_at(row * g.width + cols[k], vt, p.coords.norm());
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn stereo_points_land_where_the_plain_loop_puts_them() {
        // A tilted camera off the origin, points all about it (some beyond range, some
        // outside the map, heights some NaN), a count not a multiple of four: the batched
        // path fills the same cells with the same heights as one point at a time.
        let pose = Isometry3::from_parts(
            Translation3::new(1.3, -0.7, 0.9),
            UnitQuaternion::from_euler_angles(-1.7, 0.05, 0.4),
        );
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut r = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 100_000) as f32 / 100_000.0
        };
        let points: Vec<Point3<f32>> =
            (0..30_001).map(|_| Point3::new(r() * 16.0 - 8.0, r() * 3.0 - 1.5, r() * 14.0)).collect();
        let heights: Vec<f32> =
            (0..points.len()).map(|i| if i % 97 == 0 { f32::NAN } else { r() * 0.4 - 0.1 }).collect();
        let mut batched = RollingGrid::new(10.0, 0.05, 1.0, 0.0);
        let mut plain = batched.clone();
        let mapped = add_stereo_points(&mut batched, &pose, &points, &heights, 9.0);
        let (rot, t) = (pose.rotation.to_rotation_matrix(), pose.translation.vector);
        let mut want = 0;
        for (p, &h) in points.iter().zip(&heights).filter(|(p, _)| p.coords.norm_squared() <= 81.0) {
            let c = p.coords.cast::<f64>();
            let w = rot * c + t;
            plain.add_stereo(w.x, w.y, h, c.norm());
            want += 1;
        }
        assert_eq!(mapped, want);
        let heights_of =
            |g: &RollingGrid| g.cells.iter().map(|c| c.stereo_height_m.map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(heights_of(&batched), heights_of(&plain));
        let seen = plain.cells.iter().filter(|c| c.stereo_height_m.is_some()).count();
        assert!(seen > 1000 && seen < plain.cells.len(), "{seen} cells seen");
        // Point by point, the odom place and range to the bit (a cell rarely tells an ulp).
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            let place = Place::new(&pose, plain.geometry);
            for four in points.chunks_exact(4) {
                // SAFETY: the CPU has AVX, checked above.
                let (cells, ranges, odom) = unsafe { place.four(four) };
                for (k, p) in four.iter().enumerate() {
                    let c = p.coords.cast::<f64>();
                    let w = rot * c + t;
                    assert_eq!((odom[0][k].to_bits(), odom[1][k].to_bits()), (w.x.to_bits(), w.y.to_bits()));
                    assert_eq!((cells[k], ranges[k].to_bits()), (plain.geometry.cell_of(w.x, w.y), c.norm().to_bits()));
                }
            }
        }
    }
}

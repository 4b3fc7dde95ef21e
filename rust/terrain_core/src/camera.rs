//! Rectified pinhole cameras, in ROS's optical-frame convention (x right, y down, z forward).

use nalgebra::{Point3, Vector3};

/// A rectified (distortion-free) pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    /// Focal lengths [px].
    pub fx: f64,
    pub fy: f64,
    /// Principal point [px]; pixel (u, v) integer coordinates are pixel centres, as in ROS.
    pub cx: f64,
    pub cy: f64,
}

impl PinholeCamera {
    /// Direction through pixel (u, v), with z = 1 (so `depth_m * ray` is the 3D point).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
    /// Pixel coordinates of a point in the optical frame; `None` behind the camera.
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-9).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
    /// The pixel (column, row) whose centre is nearest to `p`'s projection, or `None` when `p` is
    /// behind the camera or projects outside the image. The project's one point → pixel rule
    /// (stereo depth images, ground votes, self-supervised labels and their evaluation).
    #[inline]
    pub fn pixel_of(&self, p: &Point3<f64>) -> Option<(usize, usize)> {
        let (u, v) = self.project(p)?;
        // round(u) lies in 0..width exactly when u lies in (-0.5, width - 0.5) (halves round
        // away from zero); the test also turns NaN away before it is rounded.
        let inside = |x: f64, n: u32| x > -0.5 && x < n as f64 - 0.5;
        (inside(u, self.width) && inside(v, self.height))
            .then(|| (crate::round::round_i64(u) as usize, crate::round::round_i64(v) as usize))
    }
    /// [`Self::pixel_of`] of each point (f32 or f64, optical frame) that has a pixel:
    /// `each(i, u, v)` in the order of the points. The same pixels to the bit, four points at a
    /// time where the CPU has AVX (the cost map projects a cloud into a depth image, and its
    /// ground cells into the image, every frame).
    pub fn pixels_of<T: Copy + Into<f64> + nalgebra::Scalar>(
        &self,
        points: &[Point3<T>],
        mut each: impl FnMut(usize, usize, usize),
    ) {
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx") {
            done = points.len() / 4 * 4;
            // SAFETY: the CPU has AVX, checked above.
            unsafe { self.pixels_of_avx(&points[..done], &mut each) };
        }
        for (i, p) in points.iter().enumerate().skip(done) {
            if let Some((u, v)) = self.pixel_of(&Point3::new(p.x.into(), p.y.into(), p.z.into())) {
                each(i, u, v);
            }
        }
    }

    /// [`Self::pixels_of`] of a whole number of fours of points on AVX: one function with the
    /// four-point kernel and `each` inlined into it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn pixels_of_avx<T: Copy + Into<f64> + nalgebra::Scalar>(
        &self,
        points: &[Point3<T>],
        each: &mut impl FnMut(usize, usize, usize),
    ) {
        for (k, four) in points.chunks_exact(4).enumerate() {
            let lanes = |f: fn(&Point3<T>) -> T| std::array::from_fn(|k| f(&four[k]).into());
            let (x, y, z) = (lanes(|p| p.x), lanes(|p| p.y), lanes(|p| p.z));
            // SAFETY: this function runs only where the CPU has AVX.
            let (mut inside, u, v) = unsafe { self.pixels_of_four(x, y, z) };
            while inside != 0 {
                let lane = inside.trailing_zeros() as usize;
                inside &= inside - 1;
                each(4 * k + lane, u[lane] as usize, v[lane] as usize);
            }
        }
    }

    /// [`Self::pixel_of`] of four points (x, y, z a lane each) in AVX lanes, the same
    /// operations in the same order: which have a pixel (bit per point) and the pixels'
    /// columns and rows.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn pixels_of_four(&self, x: [f64; 4], y: [f64; 4], z: [f64; 4]) -> (i32, [i32; 4], [i32; 4]) {
        use std::arch::x86_64::*;
        // SAFETY: four f64 read from arrays of four.
        let (x, y, z) =
            unsafe { (_mm256_loadu_pd(x.as_ptr()), _mm256_loadu_pd(y.as_ptr()), _mm256_loadu_pd(z.as_ptr())) };
        let front = _mm256_cmp_pd::<_CMP_GT_OQ>(z, _mm256_set1_pd(1e-9));
        let (half, one) = (_mm256_set1_pd(0.5), _mm256_set1_pd(1.0));
        // Projected, tested to lie in (-0.5, n - 0.5), rounded halves away from zero by the
        // truncation (as `round_i64`).
        let axis = |x: __m256d, f: f64, c: f64, n: u32| {
            let u = _mm256_add_pd(_mm256_div_pd(_mm256_mul_pd(_mm256_set1_pd(f), x), z), _mm256_set1_pd(c));
            let inside = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(u, _mm256_set1_pd(-0.5)),
                _mm256_cmp_pd::<_CMP_LT_OQ>(u, _mm256_set1_pd(n as f64 - 0.5)),
            );
            let t = _mm256_cvtepi32_pd(_mm256_cvttpd_epi32(u));
            let f = _mm256_sub_pd(u, t);
            let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(f, half), one);
            let down = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(f, _mm256_set1_pd(-0.5)), one);
            let mut out = [0i32; 4];
            // SAFETY: `out` holds four i32.
            unsafe {
                _mm_storeu_si128(
                    out.as_mut_ptr().cast(),
                    _mm256_cvttpd_epi32(_mm256_sub_pd(_mm256_add_pd(t, up), down)),
                )
            };
            (inside, out)
        };
        let (inside_u, u) = axis(x, self.fx, self.cx, self.width);
        let (inside_v, v) = axis(y, self.fy, self.cy, self.height);
        (_mm256_movemask_pd(_mm256_and_pd(front, _mm256_and_pd(inside_u, inside_v))), u, v)
    }

    /// Row-major 3x3 intrinsic matrix, as `sensor_msgs/CameraInfo.K`.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }
}

/// A rectified stereo pair: the right camera sits `baseline_m` along the left camera's +x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoCamera {
    pub left: PinholeCamera,
    /// Distance between the optical centres [m].
    pub baseline_m: f64,
}

impl StereoCamera {
    /// Row-major 3x4 projection matrix of the left (`right = false`) or right camera, as
    /// `sensor_msgs/CameraInfo.P`: the right one carries `Tx = -fx * baseline`.
    pub fn projection(&self, right: bool) -> [f64; 12] {
        let c = &self.left;
        let tx = if right { -c.fx * self.baseline_m } else { 0.0 };
        [c.fx, 0.0, c.cx, tx, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    }
    /// Disparity [px] of a point at depth `depth_m`.
    pub fn disparity_px(&self, depth_m: f64) -> f64 {
        self.left.fx * self.baseline_m / depth_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_and_project_are_inverse() {
        let c = PinholeCamera { width: 640, height: 480, fx: 500.0, fy: 510.0, cx: 320.5, cy: 240.0 };
        let p = Point3::from(c.ray(100.0, 400.0) * 3.5);
        let (u, v) = c.project(&p).unwrap();
        assert!((u - 100.0).abs() < 1e-9 && (v - 400.0).abs() < 1e-9);
        assert!((p.z - 3.5).abs() < 1e-12);
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn a_point_takes_the_pixel_nearest_its_projection() {
        let c = PinholeCamera { width: 640, height: 480, fx: 500.0, fy: 510.0, cx: 320.5, cy: 240.0 };
        let rounded = |p: &Point3<f64>| {
            let (u, v) = c.project(p)?;
            let (u, v) = (u.round(), v.round());
            (u >= 0.0 && v >= 0.0 && u < 640.0 && v < 480.0).then_some((u as usize, v as usize))
        };
        // Pixel edges and halves, just inside and outside the image, then points all round it.
        let mut pixels: Vec<(f64, f64)> = [-0.5f64, 0.5, 639.5, 479.5, -0.6, 640.0, 0.0]
            .iter()
            .flat_map(|&u| [-0.5f64, 0.5, 479.5, 480.0, 3.0].map(|v| (u, v)))
            .flat_map(|(u, v)| [(u, v), (u.next_up(), v.next_down()), (u.next_down(), v.next_up())])
            .collect();
        pixels.extend((0..20_000).map(|i| ((i * 37 % 1400) as f64 * 0.5 - 20.25, (i * 53 % 1100) as f64 * 0.5 - 30.0)));
        for (u, v) in pixels {
            let p = Point3::from(c.ray(u, v) * 2.0);
            assert_eq!(c.pixel_of(&p), rounded(&p), "pixel ({u}, {v})");
        }
        assert_eq!(c.pixel_of(&Point3::new(f64::NAN, 0.0, 1.0)), None);
    }

    #[test]
    fn a_cloud_takes_each_points_pixel() {
        // Points all about the image, behind it, on the half-pixel edges, NaN: the batch gives
        // what `pixel_of` gives each, in order.
        let cam = PinholeCamera { width: 64, height: 48, fx: 50.0, fy: 50.5, cx: 31.7, cy: 23.2 };
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut points: Vec<Point3<f32>> = (0..20_003)
            .map(|_| {
                let mut r = || {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s % 20_000) as f32 / 1000.0 - 10.0
                };
                Point3::new(r(), r(), r() * 0.6 + 4.0)
            })
            .collect();
        let edge = |u: f64| ((u - cam.cx) / cam.fx) as f32;
        points.extend([
            Point3::new(edge(-0.5), 0.0, 1.0),
            Point3::new(edge(63.5), 0.0, 1.0),
            Point3::new(edge(2.5), 0.0, 1.0),
            Point3::new(f32::NAN, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
            Point3::new(0.0, 0.0, 0.0),
        ]);
        let want: Vec<(usize, usize, usize)> =
            (0..points.len()).filter_map(|i| cam.pixel_of(&points[i].cast::<f64>()).map(|(u, v)| (i, u, v))).collect();
        let mut got = Vec::new();
        cam.pixels_of(&points, |i, u, v| got.push((i, u, v)));
        assert_eq!(got, want);
        let wide: Vec<Point3<f64>> = points.iter().map(|p| p.cast::<f64>()).collect();
        got.clear();
        cam.pixels_of(&wide, |i, u, v| got.push((i, u, v)));
        assert_eq!(got, want, "from f64 points");
        assert!(want.len() > 1000 && want.len() < points.len() - 1000, "some points in, some out");
    }

    #[test]
    fn right_projection_carries_baseline() {
        let c = PinholeCamera { width: 640, height: 480, fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 };
        let s = StereoCamera { left: c, baseline_m: 0.12 };
        assert_eq!(s.projection(true)[3], -60.0);
        assert_eq!(s.projection(false)[3], 0.0);
        assert!((s.disparity_px(2.0) - 30.0).abs() < 1e-12);
    }
}

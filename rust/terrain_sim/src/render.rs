//! Ray casting the scene from a camera: colour for the images, and class, height above ground
//! and depth for the ground truth of the very same rays.

use crate::scene::{Class, Obstacle, Scene, Shape};
use crate::texture::albedo;
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use terrain_core::PinholeCamera;

/// What one ray hits, in the ground frame G.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Distance along the (unit) ray [m].
    pub t: f64,
    pub point: Point3<f64>,
    pub normal: Vector3<f64>,
    pub class: Class,
}

fn nearest(best: &mut Option<Hit>, t: f64, point: Point3<f64>, normal: Vector3<f64>, class: Class) {
    if t > 1e-6 && best.is_none_or(|b| t < b.t) {
        *best = Some(Hit { t, point, normal, class });
    }
}

fn hit_obstacle(ob: &Obstacle, o: &Point3<f64>, d: &Vector3<f64>, best: &mut Option<Hit>) {
    let (cx, cy, h) = (ob.x_m, ob.y_m, ob.height_m);
    match ob.shape {
        Shape::Cylinder { radius_m: r } => {
            let (px, py) = (o.x - cx, o.y - cy);
            let a = d.x * d.x + d.y * d.y;
            let b = 2.0 * (px * d.x + py * d.y);
            let c = px * px + py * py - r * r;
            let disc = b * b - 4.0 * a * c;
            if a > 1e-12 && disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let p = o + d * t;
                if (0.0..=h).contains(&p.z) {
                    nearest(best, t, p, Vector3::new(p.x - cx, p.y - cy, 0.0).normalize(), ob.class);
                }
            }
            if d.z.abs() > 1e-12 {
                let t = (h - o.z) / d.z;
                let p = o + d * t;
                if (p.x - cx).powi(2) + (p.y - cy).powi(2) <= r * r {
                    nearest(best, t, p, Vector3::z(), ob.class);
                }
            }
        }
        Shape::Box { half_x_m, half_y_m, yaw_rad } => {
            let (s, c) = yaw_rad.sin_cos();
            // Into the box frame (rotate by -yaw about its centre).
            let lo = Vector3::new(c * (o.x - cx) + s * (o.y - cy), -s * (o.x - cx) + c * (o.y - cy), o.z);
            let ld = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
            let (lo_b, hi_b) = (Vector3::new(-half_x_m, -half_y_m, 0.0), Vector3::new(half_x_m, half_y_m, h));
            let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, 0usize);
            let mut sign = 1.0;
            for k in 0..3 {
                if ld[k].abs() < 1e-12 {
                    if lo[k] < lo_b[k] || lo[k] > hi_b[k] {
                        return;
                    }
                    continue;
                }
                let (mut ta, mut tb) = ((lo_b[k] - lo[k]) / ld[k], (hi_b[k] - lo[k]) / ld[k]);
                let mut sg = -1.0;
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                    sg = 1.0;
                }
                if ta > t0 {
                    t0 = ta;
                    axis = k;
                    sign = sg;
                }
                t1 = t1.min(tb);
            }
            if t0 <= t1 && t0 > 0.0 {
                let mut ln = Vector3::zeros();
                ln[axis] = sign;
                let n = Vector3::new(c * ln.x - s * ln.y, s * ln.x + c * ln.y, ln.z);
                nearest(best, t0, o + d * t0, n, ob.class);
            }
        }
        Shape::Ellipsoid { radius_x_m: rx, radius_y_m: ry } => {
            let q = Vector3::new((o.x - cx) / rx, (o.y - cy) / ry, o.z / h);
            let e = Vector3::new(d.x / rx, d.y / ry, d.z / h);
            let a = e.dot(&e);
            let b = 2.0 * q.dot(&e);
            let c = q.dot(&q) - 1.0;
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let p = o + d * t;
                if p.z >= 0.0 {
                    let n = Vector3::new((p.x - cx) / (rx * rx), (p.y - cy) / (ry * ry), p.z / (h * h)).normalize();
                    nearest(best, t, p, n, ob.class);
                }
            }
        }
    }
}

/// The first surface along the ray `o + t d` (|d| = 1), in G.
pub fn cast(scene: &Scene, o: &Point3<f64>, d: &Vector3<f64>) -> Option<Hit> {
    let mut best = None;
    if d.z < -1e-12 {
        let t = -o.z / d.z;
        let p = o + d * t;
        nearest(&mut best, t, p, Vector3::z(), scene.ground_class(p.x, p.y));
    }
    for ob in &scene.obstacles {
        hit_obstacle(ob, o, d, &mut best);
    }
    best
}

/// One rendered view: 8-bit sRGB, and per pixel the truth of the same ray.
pub struct View {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    pub class: Vec<u8>,
    /// Height of the surface above the ground plane [m]; 0 where nothing was hit.
    pub height_m: Vec<f32>,
    /// Depth along the optical axis [m]; 0 where nothing was hit (sky).
    pub depth_m: Vec<f32>,
}

const SUN: [f64; 3] = [-0.45, 0.3, 0.84];
const AMBIENT: f64 = 0.35;

fn to_srgb8(v: f64) -> u8 {
    (255.0 * v.clamp(0.0, 1.0).powf(1.0 / 2.2)).round() as u8
}

/// Renders `camera` placed at `g_from_optical` (optical frame → G).
pub fn render(scene: &Scene, camera: &PinholeCamera, g_from_optical: &Isometry3<f64>, texture_seed: u64) -> View {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut view = View {
        width: camera.width,
        height: camera.height,
        rgb: vec![0; w * h * 3],
        class: vec![0; w * h],
        height_m: vec![0.0; w * h],
        depth_m: vec![0.0; w * h],
    };
    let origin = Point3::from(g_from_optical.translation.vector);
    let sun = Vector3::from(SUN).normalize();
    view.rgb
        .par_chunks_mut(w * 3)
        .zip(view.class.par_chunks_mut(w))
        .zip(view.height_m.par_chunks_mut(w))
        .zip(view.depth_m.par_chunks_mut(w))
        .enumerate()
        .for_each(|(v, (((rgb, class), height), depth))| {
            for u in 0..w {
                let ray_opt = camera.ray(u as f64, v as f64);
                let norm = ray_opt.norm();
                let d = g_from_optical.rotation * (ray_opt / norm);
                match cast(scene, &origin, &d) {
                    Some(hit) => {
                        let cos = hit.normal.dot(&d).abs().max(0.05);
                        let footprint = hit.t / (camera.fx * cos);
                        let a = albedo(hit.class, hit.point.coords.into(), footprint, texture_seed);
                        let light = AMBIENT + (1.0 - AMBIENT) * hit.normal.dot(&sun).max(0.0);
                        for c in 0..3 {
                            rgb[3 * u + c] = to_srgb8(a[c] * light);
                        }
                        class[u] = hit.class as u8;
                        height[u] = hit.point.z.max(0.0) as f32;
                        depth[u] = (hit.t / norm) as f32;
                    }
                    None => {
                        // Sky: smooth, textureless (stereo finds nothing there, as on a real robot).
                        let up = d.z.clamp(0.0, 1.0);
                        let sky = [0.62 - 0.25 * up, 0.74 - 0.2 * up, 0.92 - 0.05 * up];
                        for c in 0..3 {
                            rgb[3 * u + c] = to_srgb8(sky[c]);
                        }
                    }
                }
            }
        });
    view
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Patch;

    fn scene_with(obstacles: Vec<Obstacle>) -> Scene {
        Scene {
            seed: 0,
            path_amplitude_m: 0.0,
            path_wavelength_m: 10.0,
            path_half_width_m: 0.5,
            patches: vec![Patch { class: Class::Mud, x_m: 5.0, y_m: 3.0, radius_x_m: 1.0, radius_y_m: 1.0 }],
            obstacles,
        }
    }

    #[test]
    fn ground_hit_and_regions() {
        let s = scene_with(vec![]);
        let o = Point3::new(0.0, 0.0, 1.0);
        let hit = cast(&s, &o, &Vector3::new(1.0, 0.0, -1.0).normalize()).unwrap();
        assert!((hit.point.x - 1.0).abs() < 1e-9 && hit.point.z.abs() < 1e-9);
        assert_eq!(hit.class, Class::Gravel);
        let hit = cast(&s, &o, &Vector3::new(5.0, 3.0, -1.0).normalize()).unwrap();
        assert_eq!(hit.class, Class::Mud);
        assert!(cast(&s, &o, &Vector3::new(1.0, 0.0, 0.1).normalize()).is_none());
    }

    #[test]
    fn obstacle_tops_are_at_their_heights() {
        for shape in [
            Shape::Cylinder { radius_m: 0.3 },
            Shape::Box { half_x_m: 0.3, half_y_m: 0.2, yaw_rad: 0.7 },
            Shape::Ellipsoid { radius_x_m: 0.3, radius_y_m: 0.25 },
        ] {
            let ob = Obstacle { class: Class::Box, x_m: 2.0, y_m: 0.0, height_m: 0.4, shape };
            let s = scene_with(vec![ob]);
            // Straight down onto the centre of the obstacle.
            let hit = cast(&s, &Point3::new(2.0, 0.0, 3.0), &-Vector3::z()).unwrap();
            assert_eq!(hit.class, Class::Box, "{shape:?}");
            assert!((hit.point.z - 0.4).abs() < 1e-9, "{shape:?}: {}", hit.point.z);
            // A horizontal ray at 10 cm height hits its side before reaching x = 2.
            let hit = cast(&s, &Point3::new(0.0, 0.0, 0.1), &Vector3::x()).unwrap();
            assert!(hit.point.x < 2.0 && hit.point.x > 1.6, "{shape:?}: {}", hit.point.x);
        }
    }
}

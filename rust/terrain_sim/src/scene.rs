//! The synthetic terrain: a ground plane with appearance regions (gravel path, short grass, mud),
//! raised-but-drivable tall grass, and obstacles of known heights.
//!
//! Everything is laid out in the *ground frame* G: x forward along the drive, y left, z along the
//! ground normal, ground at z = 0. The world (odom) frame is G tilted by `tilt` (see `lib.rs`).

use crate::rng::Rng;
use serde::Serialize;

/// Ground-truth classes. The numeric value is what the per-pixel and map class PNGs store.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[repr(u8)]
pub enum Class {
    /// No surface (the pixel sees sky).
    None = 0,
    Gravel = 1,
    ShortGrass = 2,
    /// Flat mud: stereo sees ground, but the robot must avoid it.
    Mud = 3,
    /// Raised vegetation that stereo sees as an obstacle, but the robot may drive through.
    TallGrass = 4,
    Rock = 5,
    Box = 6,
    Post = 7,
    Bush = 8,
}

impl Class {
    pub const ALL: [Class; 9] = [
        Class::None,
        Class::Gravel,
        Class::ShortGrass,
        Class::Mud,
        Class::TallGrass,
        Class::Rock,
        Class::Box,
        Class::Post,
        Class::Bush,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Class::None => "none",
            Class::Gravel => "gravel",
            Class::ShortGrass => "short_grass",
            Class::Mud => "mud",
            Class::TallGrass => "tall_grass",
            Class::Rock => "rock",
            Class::Box => "box",
            Class::Post => "post",
            Class::Bush => "bush",
        }
    }
    /// Whether the robot may drive over this class *as a surface*. Rocks lower than the robot's
    /// clearance are drivable by height, not by class: see [`Obstacle::height_m`].
    pub fn drivable(self) -> Option<bool> {
        match self {
            Class::None => None,
            Class::Gravel | Class::ShortGrass | Class::TallGrass => Some(true),
            Class::Mud | Class::Rock | Class::Box | Class::Post | Class::Bush => Some(false),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// Vertical cylinder standing on the ground.
    Cylinder { radius_m: f64 },
    /// Upright box with half-extents along its own axes, rotated by `yaw_rad` about the normal.
    Box { half_x_m: f64, half_y_m: f64, yaw_rad: f64 },
    /// Half-ellipsoid dome centred on the ground: horizontal radii given, vertical radius = height.
    Ellipsoid { radius_x_m: f64, radius_y_m: f64 },
}

/// A raised thing on the ground: its footprint centre in G, its top height and what it is.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Obstacle {
    pub class: Class,
    pub x_m: f64,
    pub y_m: f64,
    /// Height of its top above the ground [m].
    pub height_m: f64,
    pub shape: Shape,
}

/// A flat elliptic region of the ground with its own appearance (mud puddles).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Patch {
    pub class: Class,
    pub x_m: f64,
    pub y_m: f64,
    pub radius_x_m: f64,
    pub radius_y_m: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    pub seed: u64,
    /// Gravel path centre line: y = amplitude * sin(2π x / wavelength).
    pub path_amplitude_m: f64,
    pub path_wavelength_m: f64,
    pub path_half_width_m: f64,
    pub patches: Vec<Patch>,
    pub obstacles: Vec<Obstacle>,
}

impl Scene {
    pub fn path_center_y(&self, x: f64) -> f64 {
        self.path_amplitude_m * (std::f64::consts::TAU * x / self.path_wavelength_m).sin()
    }
    pub fn path_heading(&self, x: f64) -> f64 {
        let k = std::f64::consts::TAU / self.path_wavelength_m;
        (self.path_amplitude_m * k * (k * x).cos()).atan()
    }

    /// Class of the bare ground at (x, y) in G.
    pub fn ground_class(&self, x: f64, y: f64) -> Class {
        for p in &self.patches {
            let dx = (x - p.x_m) / p.radius_x_m;
            let dy = (y - p.y_m) / p.radius_y_m;
            if dx * dx + dy * dy <= 1.0 {
                return p.class;
            }
        }
        if (y - self.path_center_y(x)).abs() <= self.path_half_width_m {
            Class::Gravel
        } else {
            Class::ShortGrass
        }
    }

    /// The default layout along a `length_m` drive: what the scenario tests need is always there
    /// (mud on and beside the path, tall grass beside it, obstacles above 15 cm and below 4 cm);
    /// the seed moves and sizes them.
    pub fn generate(seed: u64, length_m: f64) -> Scene {
        let mut rng = Rng::unmixed(seed);
        let mut scene = Scene {
            seed,
            path_amplitude_m: 0.8,
            path_wavelength_m: 16.0,
            path_half_width_m: 0.8,
            patches: Vec::new(),
            obstacles: Vec::new(),
        };
        let view_m = length_m + 14.0; // the camera sees ~12 m ahead of the last pose
                                      // Mud: one puddle on the path ahead, one beside it, then more every ~7 m.
        let mut x = 4.0;
        let mut on_path = true;
        while x < view_m {
            let offset = if on_path { rng.uniform(-0.3, 0.3) } else { rng.uniform(1.6, 2.6) * side(&mut rng) };
            let y = scene.path_center_y(x) + offset;
            scene.patches.push(Patch {
                class: Class::Mud,
                x_m: x,
                y_m: y,
                radius_x_m: rng.uniform(0.6, 1.0),
                radius_y_m: rng.uniform(0.4, 0.7),
            });
            on_path = !on_path;
            x += rng.uniform(3.5, 5.0);
        }
        let mut placed: Vec<(f64, f64, f64)> = scene.patches.iter().map(|p| (p.x_m, p.y_m, p.radius_x_m)).collect();
        let mut place = |rng: &mut Rng, scene: &Scene, r: f64, near: (f64, f64), x_lo: f64| -> (f64, f64) {
            for _ in 0..200 {
                let x = rng.uniform(x_lo, view_m);
                let y = scene.path_center_y(x) + rng.uniform(near.0, near.1) * side(rng);
                if placed.iter().all(|&(px, py, pr)| (px - x).hypot(py - y) > pr + r + 0.3) {
                    placed.push((x, y, r));
                    return (x, y);
                }
            }
            panic!("scene generation could not place an object; seed {seed}");
        };
        // Tall grass stands beside the path: drivable, and 8-13 cm high — above the stereo-only
        // obstacle height (4 cm), so stereo alone calls it an obstacle, but below the paper's
        // 15 cm override, so the taught classifier decides (§5.2.3).
        for _ in 0..((view_m / 6.0) as usize).max(3) {
            let r = rng.uniform(0.8, 1.3);
            let (x, y) = place(&mut rng, &scene, r, (1.0 + r, 2.6 + r), 2.0);
            scene.obstacles.push(Obstacle {
                class: Class::TallGrass,
                x_m: x,
                y_m: y,
                height_m: rng.uniform(0.08, 0.13),
                shape: Shape::Cylinder { radius_m: r },
            });
        }
        // Obstacles over 15 cm, cycling through the kinds.
        let kinds = [Class::Box, Class::Rock, Class::Post, Class::Bush];
        for i in 0..((view_m / 1.6) as usize).max(8) {
            let class = kinds[i % kinds.len()];
            let (shape, height, r) = match class {
                Class::Box => {
                    let (hx, hy) = (rng.uniform(0.15, 0.3), rng.uniform(0.15, 0.3));
                    (
                        Shape::Box { half_x_m: hx, half_y_m: hy, yaw_rad: rng.uniform(0.0, 1.5) },
                        rng.uniform(0.25, 0.5),
                        hx.hypot(hy),
                    )
                }
                Class::Rock => {
                    let r = rng.uniform(0.2, 0.35);
                    (
                        Shape::Ellipsoid { radius_x_m: r, radius_y_m: r * rng.uniform(0.7, 1.0) },
                        rng.uniform(0.18, 0.35),
                        r,
                    )
                }
                Class::Post => (Shape::Cylinder { radius_m: rng.uniform(0.05, 0.09) }, rng.uniform(0.7, 1.2), 0.1),
                _ => {
                    let r = rng.uniform(0.35, 0.6);
                    (Shape::Ellipsoid { radius_x_m: r, radius_y_m: r }, rng.uniform(0.4, 0.75), r)
                }
            };
            let (x, y) = place(&mut rng, &scene, r, (scene.path_half_width_m + r + 0.2, 5.0), 2.5);
            scene.obstacles.push(Obstacle { class, x_m: x, y_m: y, height_m: height, shape });
        }
        // Low, flat rocks (under 4 cm): drivable by height, some on the path itself.
        for i in 0..6 {
            let r = rng.uniform(0.12, 0.2);
            let near = if i % 2 == 0 { (0.0, 0.5) } else { (1.0, 3.0) };
            let (x, y) = place(&mut rng, &scene, r, near, 2.0);
            scene.obstacles.push(Obstacle {
                class: Class::Rock,
                x_m: x,
                y_m: y,
                height_m: rng.uniform(0.015, 0.035),
                shape: Shape::Ellipsoid { radius_x_m: r, radius_y_m: r * 0.8 },
            });
        }
        scene
    }
}

fn side(rng: &mut Rng) -> f64 {
    if rng.next_u64() & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

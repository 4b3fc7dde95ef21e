//! Ground truth beside the bag, in `<name>_truth/`:
//!
//! - `scene.json`: config, camera, class names, every obstacle with its height, map geometry;
//! - `frames.csv`: frame index, stamp, pose of the left optical frame in odom;
//! - `frames/NNNNNN_class.png` (8-bit class id), `_height_mm.png` (16-bit, height above ground
//!   [mm]), `_depth_mm.png` (16-bit, optical-axis depth [mm], 0 = nothing hit) per frame;
//! - `map_class.png`, `map_height_mm.png`: top-down truth in odom, row 0 at the map's max y,
//!   column 0 at its min x (as the map image is viewed from above, x right, y up).

use crate::render::{cast, View};
use crate::scene::{Class, Scene};
use crate::SimConfig;
use image::{GrayImage, ImageBuffer, Luma};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;
use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};
use terrain_bag::Time;

/// Map extent [m] around the drive, in odom.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct MapGeometry {
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    pub resolution_m: f64,
    pub width: u32,
    pub height: u32,
}

pub struct TruthWriter {
    partial: PathBuf,
    done: PathBuf,
    csv: String,
}

fn gray16(w: u32, h: u32, data: impl Iterator<Item = u16>) -> ImageBuffer<Luma<u16>, Vec<u16>> {
    ImageBuffer::from_raw(w, h, data.collect()).expect("size matches")
}

fn save<P: image::PixelWithColorType, C: std::ops::Deref<Target = [P::Subpixel]>>(
    img: &ImageBuffer<P, C>,
    p: &Path,
) -> io::Result<()>
where
    [P::Subpixel]: image::EncodableLayout,
{
    img.save(p).map_err(|e| io::Error::other(format!("{}: {e}", p.display())))
}

impl TruthWriter {
    pub fn create(out_dir: &Path, name: &str) -> io::Result<Self> {
        let done = out_dir.join(format!("{name}_truth"));
        let partial = out_dir.join(format!("{name}_truth.partial"));
        if partial.exists() {
            std::fs::remove_dir_all(&partial)?;
        }
        std::fs::create_dir_all(partial.join("frames"))?;
        let csv = "frame,stamp_sec,stamp_nsec,x_m,y_m,z_m,qx,qy,qz,qw\n".to_string();
        Ok(TruthWriter { partial, done, csv })
    }

    pub fn frame(&mut self, i: usize, stamp: Time, odom_from_left: &Isometry3<f64>, view: &View) -> io::Result<()> {
        let base = self.partial.join("frames").join(format!("{i:06}"));
        let (w, h) = (view.width, view.height);
        save(
            &GrayImage::from_raw(w, h, view.class.clone()).expect("size"),
            &base.with_file_name(format!("{i:06}_class.png")),
        )?;
        save(
            &gray16(w, h, view.height_m.iter().map(|&m| to_mm(m))),
            &base.with_file_name(format!("{i:06}_height_mm.png")),
        )?;
        save(
            &gray16(w, h, view.depth_m.iter().map(|&m| to_mm(m))),
            &base.with_file_name(format!("{i:06}_depth_mm.png")),
        )?;
        let t = odom_from_left.translation.vector;
        let q = odom_from_left.rotation.coords;
        writeln!(
            self.csv,
            "{i},{},{},{:.6},{:.6},{:.6},{:.9},{:.9},{:.9},{:.9}",
            stamp.sec, stamp.nsec, t.x, t.y, t.z, q.x, q.y, q.z, q.w
        )
        .unwrap();
        Ok(())
    }

    pub fn finish(self, scene: &Scene, cfg: &SimConfig) -> io::Result<PathBuf> {
        std::fs::write(self.partial.join("frames.csv"), &self.csv)?;
        let geom = map_geometry(cfg);
        let (classes, heights) = top_down(scene, cfg, &geom);
        save(
            &GrayImage::from_raw(geom.width, geom.height, classes).expect("size"),
            &self.partial.join("map_class.png"),
        )?;
        save(&gray16(geom.width, geom.height, heights.into_iter()), &self.partial.join("map_height_mm.png"))?;
        let classes: Vec<_> = Class::ALL
            .iter()
            .map(|c| serde_json::json!({"id": *c as u8, "name": c.name(), "drivable": c.drivable()}))
            .collect();
        let meta = serde_json::json!({
            "format": "terrain_sim truth v1",
            "generator": crate::GENERATOR,
            "config": cfg,
            "camera": { "fx": cfg.focal_px, "fy": cfg.focal_px, "cx": cfg.stereo().left.cx, "cy": cfg.stereo().left.cy,
                        "width": cfg.width, "height": cfg.height, "baseline_m": cfg.baseline_m },
            "ground_normal_odom": crate::ground_normal_odom(cfg).as_slice(),
            "classes": classes,
            "scene": scene,
            "map": geom,
        });
        std::fs::write(
            self.partial.join("scene.json"),
            serde_json::to_string_pretty(&meta).map_err(io::Error::other)?,
        )?;
        if self.done.exists() {
            std::fs::remove_dir_all(&self.done)?;
        }
        std::fs::rename(&self.partial, &self.done)?;
        Ok(self.done)
    }
}

fn to_mm(m: f32) -> u16 {
    (m * 1000.0).round().clamp(0.0, u16::MAX as f32) as u16
}

/// The truth map covers the drive plus the camera's view ahead and to the sides.
pub fn map_geometry(cfg: &SimConfig) -> MapGeometry {
    let res = cfg.map_resolution_m;
    let (x0, x1, y0, y1) = (-2.0, cfg.speed_mps * cfg.duration_s + 14.0, -8.0, 8.0);
    MapGeometry {
        origin_x_m: x0,
        origin_y_m: y0,
        resolution_m: res,
        width: ((x1 - x0) / res).round() as u32,
        height: ((y1 - y0) / res).round() as u32,
    }
}

/// Class and height [mm] of the top surface at each map cell centre, by casting straight down.
fn top_down(scene: &Scene, cfg: &SimConfig, g: &MapGeometry) -> (Vec<u8>, Vec<u16>) {
    let g_from_odom = cfg.odom_from_ground().inverse();
    let down = g_from_odom.rotation * -Vector3::z();
    let mut classes = vec![0u8; (g.width * g.height) as usize];
    let mut heights = vec![0u16; classes.len()];
    for row in 0..g.height {
        let y = g.origin_y_m + (g.height - 1 - row) as f64 * g.resolution_m + g.resolution_m / 2.0;
        for col in 0..g.width {
            let x = g.origin_x_m + col as f64 * g.resolution_m + g.resolution_m / 2.0;
            let o = g_from_odom * Point3::new(x, y, 20.0);
            if let Some(hit) = cast(scene, &o, &down) {
                let k = (row * g.width + col) as usize;
                classes[k] = hit.class as u8;
                heights[k] = to_mm(hit.point.z.max(0.0) as f32);
            }
        }
    }
    (classes, heights)
}

/// Whether a truth folder was written by this version of the simulator (see [`crate::GENERATOR`]).
pub fn is_current(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("scene.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .is_some_and(|v| v["generator"] == crate::GENERATOR)
}

/// Reads a truth folder back (tests, the demo's summary).
pub struct TruthSet {
    dir: PathBuf,
    stamps: Vec<Time>,
    /// Pose of the left optical frame in odom, per frame.
    poses: Vec<Isometry3<f64>>,
    pub width: u32,
    pub height: u32,
    pub meta: serde_json::Value,
}

fn bad(dir: &Path, what: impl std::fmt::Display) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("truth {}: {what}", dir.display()))
}

impl TruthSet {
    pub fn open(dir: &Path) -> io::Result<Self> {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json"))?).map_err(|e| bad(dir, e))?;
        let dim = |k: &str| {
            meta["camera"][k].as_u64().map(|v| v as u32).ok_or_else(|| bad(dir, format!("scene.json lacks camera.{k}")))
        };
        let (width, height) = (dim("width")?, dim("height")?);
        let (mut stamps, mut poses) = (Vec::new(), Vec::new());
        for line in std::fs::read_to_string(dir.join("frames.csv"))?.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let err = || bad(dir, format!("frames.csv line {line:?}"));
            let num = |i: usize| f.get(i).and_then(|v| v.parse::<u32>().ok()).ok_or_else(err);
            let real = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).ok_or_else(err);
            stamps.push(Time { sec: num(1)?, nsec: num(2)? });
            let q = nalgebra::Quaternion::new(real(9)?, real(6)?, real(7)?, real(8)?);
            poses.push(Isometry3::from_parts(
                nalgebra::Translation3::new(real(3)?, real(4)?, real(5)?),
                nalgebra::UnitQuaternion::from_quaternion(q),
            ));
        }
        Ok(TruthSet { dir: dir.to_path_buf(), stamps, poses, width, height, meta })
    }
    pub fn frames(&self) -> usize {
        self.stamps.len()
    }
    /// The frame rendered at exactly `stamp` (stereo_image_proc keeps the camera's stamps).
    pub fn frame_at(&self, stamp: Time) -> Option<usize> {
        self.stamps.binary_search(&stamp).ok()
    }
    pub fn stamp(&self, frame: usize) -> Time {
        self.stamps[frame]
    }
    /// odom ← left optical frame at `frame`.
    pub fn odom_from_camera(&self, frame: usize) -> Isometry3<f64> {
        self.poses[frame]
    }
    /// The true ground plane in the left optical frame at `frame`: (unit up normal, camera height [m]).
    pub fn ground_in_camera(&self, frame: usize) -> io::Result<(Vector3<f64>, f64)> {
        let n = self.meta["ground_normal_odom"]
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad(&self.dir, "scene.json lacks ground_normal_odom"))?;
        let n_odom =
            Vector3::new(n[0].as_f64().unwrap_or(0.0), n[1].as_f64().unwrap_or(0.0), n[2].as_f64().unwrap_or(1.0));
        let pose = self.poses[frame];
        // The ground plane passes through the odom origin (the drive starts on it).
        Ok((pose.rotation.inverse() * n_odom, n_odom.dot(&pose.translation.vector)))
    }
    /// Pinhole intrinsics (fx, fy, cx, cy) of the left camera.
    pub fn intrinsics(&self) -> (f64, f64, f64, f64) {
        let c = &self.meta["camera"];
        let g = |k: &str| c[k].as_f64().unwrap_or(f64::NAN);
        (g("fx"), g("fy"), g("cx"), g("cy"))
    }
    fn path(&self, frame: usize, what: &str) -> PathBuf {
        self.dir.join("frames").join(format!("{frame:06}_{what}.png"))
    }
    fn gray16(&self, frame: usize, what: &str) -> io::Result<Vec<u16>> {
        let p = self.path(frame, what);
        Ok(image::open(&p).map_err(|e| bad(&self.dir, format!("{}: {e}", p.display())))?.into_luma16().into_raw())
    }
    /// Optical-axis depth per pixel [m]; 0 where the pixel sees sky.
    pub fn depth_m(&self, frame: usize) -> io::Result<Vec<f32>> {
        Ok(self.gray16(frame, "depth_mm")?.into_iter().map(|mm| mm as f32 / 1000.0).collect())
    }
    /// Height above the ground plane per pixel [m].
    pub fn height_m(&self, frame: usize) -> io::Result<Vec<f32>> {
        Ok(self.gray16(frame, "height_mm")?.into_iter().map(|mm| mm as f32 / 1000.0).collect())
    }
    /// The top-down truth map.
    pub fn map(&self) -> io::Result<TruthMap> {
        let geometry: MapGeometry = serde_json::from_value(self.meta["map"].clone())
            .map_err(|e| bad(&self.dir, format!("scene.json map: {e}")))?;
        let open = |name: &str| image::open(self.dir.join(name)).map_err(|e| bad(&self.dir, format!("{name}: {e}")));
        let class = open("map_class.png")?.into_luma8().into_raw();
        let height_m = open("map_height_mm.png")?
            .into_luma16()
            .into_raw()
            .into_iter()
            .map(|mm| mm as f32 / 1000.0)
            .collect::<Vec<_>>();
        let n = (geometry.width * geometry.height) as usize;
        if class.len() != n || height_m.len() != n {
            return Err(bad(&self.dir, "map images do not match the map geometry"));
        }
        Ok(TruthMap { geometry, class, height_m })
    }
    /// [`Class`] id per pixel.
    pub fn class(&self, frame: usize) -> io::Result<Vec<u8>> {
        let p = self.path(frame, "class");
        Ok(image::open(&p).map_err(|e| bad(&self.dir, format!("{}: {e}", p.display())))?.into_luma8().into_raw())
    }
}

/// The top-down truth: per odom cell, its class and the height of what stands there [m].
pub struct TruthMap {
    pub geometry: MapGeometry,
    /// Row 0 at the map's max y, as the PNGs.
    pub class: Vec<u8>,
    pub height_m: Vec<f32>,
}

impl TruthMap {
    /// Every cell as (odom x, odom y, class, height [m]) at the cell's centre.
    pub fn cells(&self) -> impl Iterator<Item = (f64, f64, u8, f32)> + '_ {
        let g = self.geometry;
        (0..g.height as usize).flat_map(move |row| {
            (0..g.width as usize).map(move |col| {
                let k = row * g.width as usize + col;
                let x = g.origin_x_m + (col as f64 + 0.5) * g.resolution_m;
                let y = g.origin_y_m + ((g.height as usize - 1 - row) as f64 + 0.5) * g.resolution_m;
                (x, y, self.class[k], self.height_m[k])
            })
        })
    }

    /// The class at odom (x, y), if inside the map.
    pub fn class_at(&self, x: f64, y: f64) -> Option<u8> {
        let g = self.geometry;
        let (col, up) = ((x - g.origin_x_m) / g.resolution_m, (y - g.origin_y_m) / g.resolution_m);
        if col < 0.0 || up < 0.0 || col >= g.width as f64 || up >= g.height as f64 {
            return None;
        }
        Some(self.class[(g.height as usize - 1 - up as usize) * g.width as usize + col as usize])
    }
}

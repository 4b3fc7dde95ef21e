//! A small ImageNet-style folder made from PCL's real RGB-D floor frames (BSD-3): 64×64 crops
//! where the truth mask is one class — carpet (drivable) or the hard floor and objects
//! (obstacle) — as two class folders, plus one corrupt file.

use std::path::{Path, PathBuf};

pub const FRAMES: [&str; 3] =
    ["frame_20121214T142255.814212", "frame_20121214T142256.068683", "frame_20121214T142256.332395"];

pub fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/rgbd_floor").join(rel)
}

/// Crops of `frames` into `root/carpet/` and `root/obstacle/`, at most `per_class` each; with
/// `val`, every other crop goes to `val/` instead (the same distribution, other images).
#[allow(dead_code)]
pub fn make_folder(root: &Path, val: Option<&Path>, frames: &[&str], per_class: usize) {
    for class in ["carpet", "obstacle"] {
        std::fs::create_dir_all(root.join(class)).unwrap();
        if let Some(v) = val {
            std::fs::create_dir_all(v.join(class)).unwrap();
        }
    }
    let mut counts = [0usize; 2];
    let mut seen = [0usize; 2];
    for name in frames {
        let img = image::open(data(&format!("{name}.png"))).unwrap().to_rgb8();
        let truth = image::open(data(&format!("{name}_truth.png"))).unwrap().to_luma8();
        for y in (0..480 - 64).step_by(24) {
            for x in (0..640 - 64).step_by(24) {
                let mut n = [0usize; 3];
                for yy in y..y + 64 {
                    for xx in x..x + 64 {
                        n[truth.get_pixel(xx as u32, yy as u32).0[0].min(2) as usize] += 1;
                    }
                }
                let Some(c) = (1..=2).find(|&c| n[c] * 10 >= 64 * 64 * 9) else { continue };
                seen[c - 1] += 1;
                let dir = match val {
                    Some(v) if seen[c - 1] % 2 == 0 => v,
                    _ if counts[c - 1] >= per_class => continue,
                    _ => {
                        counts[c - 1] += 1;
                        root
                    }
                };
                if dir != root && seen[c - 1] / 2 > per_class {
                    continue;
                }
                let crop = image::imageops::crop_imm(&img, x as u32, y as u32, 64, 64).to_image();
                crop.save(dir.join(["carpet", "obstacle"][c - 1]).join(format!("{name}_{x}_{y}.png"))).unwrap();
            }
        }
    }
    assert!(counts.iter().all(|&c| c >= per_class / 2), "too few uniform crops: {counts:?}");
}

#[allow(dead_code)]
pub fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("terrain_train_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

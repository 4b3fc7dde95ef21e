//! Makes the hand-made stroke and evaluation masks of the RGB-D floor frames
//! (`data/rgbd_floor/`), so how they were made is on record:
//! - truth: 2 (obstacle) where the point stands more than 4 cm above the fitted floor (laptop,
//!   box, cart, cartons, panel) or on the hard floor beyond the metal strip; 1 (drivable) on the
//!   carpet; 0 (not evaluated) without depth or within 8 px of the strip or of an object's edge.
//!   The strip's line is read off each image by eye.
//! - strokes (first frame only): a few short painted bars per region, as a person would.
//!
//!   cargo run -p terrain_geometry --example floor_masks
use terrain_geometry::ground::heights;
use terrain_geometry::pcd::Pcd;
use terrain_geometry::{GroundParams, GroundPlane};

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // (frame, strip's y at x = 0 and at x = 640) as read off the images.
    let frames = [
        ("frame_20121214T142255.814212", 142.0, 160.0),
        ("frame_20121214T142256.068683", 134.0, 152.0),
        ("frame_20121214T142256.332395", 135.0, 148.0),
    ];
    for (name, y0, y1) in frames {
        let pcd = Pcd::load(&root.join(format!("data/pcl_testdata/grabber_sequences/{name}.pcd"))).unwrap();
        let cloud = pcd.cloud();
        let ground = GroundPlane::fit(
            &cloud,
            &GroundParams { max_tilt_deg: 25.0, ..GroundParams::for_camera_pitch(45.0) },
            None,
        )
        .unwrap();
        let h = heights(&cloud, &ground);
        let (w, hgt) = (pcd.width as usize, pcd.height as usize);
        let mut height = vec![f32::NAN; w * hgt];
        for (i, &(u, v)) in cloud.pixel.as_ref().unwrap().iter().enumerate() {
            height[v as usize * w + u as usize] = h[i];
        }
        let raised = |u: usize, v: usize| height[v * w + u] > 0.04;
        let mut truth = vec![0u8; w * hgt];
        for v in 0..hgt {
            for u in 0..w {
                let k = v * w + u;
                if height[k].is_nan() {
                    continue;
                }
                // Keep 8 px away from object outlines: depth edges blur both ways.
                let near_edge = (v.saturating_sub(8)..(v + 9).min(hgt)).any(|vv| {
                    (u.saturating_sub(8)..(u + 9).min(w))
                        .any(|uu| !height[vv * w + uu].is_nan() && raised(uu, vv) != raised(u, v))
                });
                if near_edge {
                    continue;
                }
                let strip = y0 + (y1 - y0) * u as f64 / 640.0;
                truth[k] = if raised(u, v) || (v as f64) < strip - 8.0 {
                    2
                } else if (v as f64) > strip + 8.0 {
                    1
                } else {
                    0
                };
            }
        }
        image::GrayImage::from_raw(w as u32, hgt as u32, truth.clone())
            .unwrap()
            .save(root.join(format!("data/rgbd_floor/{name}_truth.png")))
            .unwrap();
        if name.ends_with("814212") {
            // (x0, y0, x1, y1, class): carpet in three places, hard floor twice, laptop, box, cartons.
            let bars = [
                (100, 380, 300, 386, 1),
                (400, 420, 600, 426, 1),
                (30, 200, 36, 300, 1),
                (50, 80, 200, 86, 2),
                (300, 100, 420, 106, 2),
                (170, 200, 330, 206, 2),
                (400, 230, 480, 236, 2),
                (460, 40, 520, 46, 2),
            ];
            let mut strokes = vec![0u8; w * hgt];
            for (x0, ya, x1, yb, c) in bars {
                for v in ya..yb {
                    for u in x0..x1 {
                        strokes[v * w + u] = c;
                    }
                }
            }
            image::GrayImage::from_raw(w as u32, hgt as u32, strokes)
                .unwrap()
                .save(root.join(format!("data/rgbd_floor/{name}_strokes.png")))
                .unwrap();
        }
        println!(
            "{name}: truth {} drivable, {} obstacle",
            truth.iter().filter(|&&t| t == 1).count(),
            truth.iter().filter(|&&t| t == 2).count()
        );
    }
}

//! An ImageNet-style folder: one sub-folder per class (sorted names are the class indices, as
//! ILSVRC-2012's train layout and torchvision's ImageFolder have it), JPEG/PNG/BMP images in
//! each. Images are read on demand and scaled to 128×128 (§3.1.2); one that does not decode is
//! skipped with a warning, once.

use crate::augment::SOURCE;
use crate::rng::Rng;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("{0}: no class sub-folders with images (expected ROOT/CLASS/IMAGE.jpg)")]
    Empty(String),
    #[error("{0}: classes differ from the training folder's ({1})")]
    Classes(String, String),
}

pub struct ImageFolder {
    pub root: PathBuf,
    pub classes: Vec<String>,
    /// (image, class index), sorted by class then file name.
    pub items: Vec<(PathBuf, usize)>,
    /// Files already reported as unreadable.
    warned: Mutex<HashSet<PathBuf>>,
}

/// Whether a file is an image the trainers read (by extension: JPEG, PNG, BMP).
pub fn is_image(p: &Path) -> bool {
    matches!(
        p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref(),
        Some("jpg" | "jpeg" | "png" | "bmp" | "jpe")
    )
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let io = |e| DatasetError::Io(dir.display().to_string(), e);
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(io)?.map(|e| e.map(|e| e.path())).collect::<Result<_, _>>().map_err(io)?;
    v.sort();
    Ok(v)
}

/// Every image file under `dir`, recursively, in sorted order (distillation's input folders).
pub fn images_under(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut out = Vec::new();
    for p in sorted_entries(dir)? {
        if p.is_dir() {
            out.extend(images_under(&p)?);
        } else if p.is_file() && is_image(&p) {
            out.push(p);
        }
    }
    Ok(out)
}

impl ImageFolder {
    pub fn open(root: &Path) -> Result<ImageFolder, DatasetError> {
        let mut classes = Vec::new();
        let mut items = Vec::new();
        for dir in sorted_entries(root)?.into_iter().filter(|p| p.is_dir()) {
            let files: Vec<PathBuf> =
                sorted_entries(&dir)?.into_iter().filter(|p| p.is_file() && is_image(p)).collect();
            if files.is_empty() {
                continue;
            }
            let class = classes.len();
            classes.push(dir.file_name().unwrap().to_string_lossy().into_owned());
            items.extend(files.into_iter().map(|f| (f, class)));
        }
        if items.is_empty() {
            return Err(DatasetError::Empty(root.display().to_string()));
        }
        Ok(ImageFolder { root: root.to_path_buf(), classes, items, warned: Mutex::new(HashSet::new()) })
    }

    /// A validation folder: its class names must be the training folder's, in order, so the
    /// indices mean the same classes.
    pub fn open_like(root: &Path, train: &ImageFolder) -> Result<ImageFolder, DatasetError> {
        let v = ImageFolder::open(root)?;
        if v.classes.iter().any(|c| !train.classes.contains(c)) {
            return Err(DatasetError::Classes(root.display().to_string(), format!("{} classes", train.classes.len())));
        }
        // Re-index to the training classes (a validation folder may lack some).
        let items = v
            .items
            .iter()
            .map(|(p, c)| (p.clone(), train.classes.iter().position(|t| *t == v.classes[*c]).unwrap()))
            .collect();
        Ok(ImageFolder { classes: train.classes.clone(), items, ..v })
    }

    /// Image `i` scaled to 128×128 RGB, or `None` (warned about once) when it does not decode.
    pub fn load(&self, i: usize) -> Option<Vec<u8>> {
        let path = &self.items[i].0;
        match image::open(path) {
            Ok(img) => Some(
                image::imageops::resize(
                    &img.to_rgb8(),
                    SOURCE as u32,
                    SOURCE as u32,
                    image::imageops::FilterType::Triangle,
                )
                .into_raw(),
            ),
            Err(e) => {
                if self.warned.lock().unwrap().insert(path.clone()) {
                    eprintln!("warning: skipping {}: {e}", path.display());
                }
                None
            }
        }
    }

    /// The item order of a shuffle under `seed` (the same seed, the same order).
    pub fn shuffled(&self, rng: &mut Rng) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.items.len()).collect();
        rng.shuffle(&mut order);
        order
    }

    /// §3.1.1: the mean RGB (0–255) of the first `n` images of the shuffled set (10 000 in the
    /// paper), over their 128×128 versions; unreadable ones skipped.
    pub fn mean_rgb(&self, seed: u64, n: usize) -> [f32; 3] {
        use rayon::prelude::*;
        let order = self.shuffled(&mut Rng::keyed(seed, &[0xA11]));
        let sums: Vec<([f64; 3], u64)> = order
            .iter()
            .take(n)
            .collect::<Vec<_>>()
            .par_iter()
            .filter_map(|&&i| self.load(i))
            .map(|px| {
                let mut s = [0.0f64; 3];
                for p in px.chunks_exact(3) {
                    for c in 0..3 {
                        s[c] += p[c] as f64;
                    }
                }
                (s, (px.len() / 3) as u64)
            })
            .collect();
        let total: u64 = sums.iter().map(|s| s.1).sum::<u64>().max(1);
        [0, 1, 2].map(|c| (sums.iter().map(|s| s.0[c]).sum::<f64>() / total as f64) as f32)
    }
}

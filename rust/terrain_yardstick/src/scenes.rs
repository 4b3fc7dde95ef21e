//! Real frames with truth, by scene. A scene is a folder of frames (`*.png`, `*.jpg`), each
//! with its truth as polygons (`NAME.truth`, see [`crate::polygon_truth`]), as a class-id PNG beside it
//! (`NAME_truth.png`), or as `NAME.png` in a `truth/`, `gt/`, `labels/` or `masks/` folder (the
//! frames may then sit in `images/`). A folder holding no frames of its own is a set of scenes:
//! each subfolder one.

use crate::polygon_truth::Truth;
use std::path::{Path, PathBuf};

pub struct Frame {
    pub name: String,
    pub width: usize,
    pub height: usize,
    /// Interleaved RGB (grey frames are made RGB).
    pub rgb: Vec<u8>,
    /// Class id per pixel.
    pub truth: Vec<u8>,
}

pub struct Scene {
    pub name: String,
    pub frames: Vec<Frame>,
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{0}")]
    Io(String),
    #[error(transparent)]
    Truth(#[from] crate::polygon_truth::TruthError),
    #[error("{frame}: the frame is {frame_size:?} but its truth {truth_size:?}")]
    Size { frame: String, frame_size: (usize, usize), truth_size: (usize, usize) },
    #[error("{0}: no frames with truth (NAME.truth, NAME_truth.png, or NAME.png in truth/, gt/, labels/ or masks/) in it or its subfolders")]
    Empty(String),
}

fn io(p: &Path, e: impl std::fmt::Display) -> SceneError {
    SceneError::Io(format!("{}: {e}", p.display()))
}

fn is_frame(p: &Path) -> bool {
    let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) && !stem.ends_with("_truth") && !stem.ends_with("_overlay")
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, SceneError> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(|e| io(dir, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

/// Folders a scene's truth masks may sit in, beside its frames or beside their `images/`.
const TRUTH_FOLDERS: [&str; 4] = ["truth", "gt", "labels", "masks"];

/// Where a frame's truth is, if anywhere.
fn truth_of(frame: &Path) -> Option<PathBuf> {
    let (dir, stem) = (frame.parent()?, frame.file_stem()?.to_str()?);
    let up =
        if dir.file_name().is_some_and(|n| n == "images") { dir.parent()?.to_path_buf() } else { dir.to_path_buf() };
    let beside = [dir.join(format!("{stem}.truth")), dir.join(format!("{stem}_truth.png"))];
    let folders = TRUTH_FOLDERS
        .iter()
        .flat_map(|f| [dir.join(f).join(format!("{stem}.png")), up.join(f).join(format!("{stem}.png"))]);
    beside.into_iter().chain(folders).find(|p| p.is_file())
}

fn load_frame(path: &Path, truth_path: &Path) -> Result<Frame, SceneError> {
    let img = image::open(path).map_err(|e| io(path, e))?.to_rgb8();
    let (width, height) = (img.width() as usize, img.height() as usize);
    let (truth, size) = if truth_path.extension().is_some_and(|e| e == "truth") {
        let t = Truth::load(truth_path)?;
        ((t.rasterise()), (t.width, t.height))
    } else {
        let m = image::open(truth_path).map_err(|e| io(truth_path, e))?.to_luma8();
        let size = (m.width() as usize, m.height() as usize);
        (m.into_raw(), size)
    };
    if size != (width, height) {
        return Err(SceneError::Size {
            frame: path.display().to_string(),
            frame_size: (width, height),
            truth_size: size,
        });
    }
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("frame").to_string();
    Ok(Frame { name, width, height, rgb: img.into_raw(), truth })
}

/// One scene: the frames (with truth) of `dir`, or of `dir/images`.
pub fn load_scene(dir: &Path) -> Result<Option<Scene>, SceneError> {
    let images = if dir.join("images").is_dir() { dir.join("images") } else { dir.to_path_buf() };
    let mut frames = Vec::new();
    for p in sorted_entries(&images)?.into_iter().filter(|p| p.is_file() && is_frame(p)) {
        if let Some(t) = truth_of(&p) {
            frames.push(load_frame(&p, &t)?);
        }
    }
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("scene").to_string();
    Ok((!frames.is_empty()).then_some(Scene { name, frames }))
}

/// The scenes of each folder: the folder itself, or else each of its subfolders.
pub fn load(dirs: &[PathBuf]) -> Result<Vec<Scene>, SceneError> {
    let mut scenes = Vec::new();
    for d in dirs {
        if let Some(s) = load_scene(d)? {
            scenes.push(s);
            continue;
        }
        let before = scenes.len();
        for sub in sorted_entries(d)?
            .into_iter()
            .filter(|p| p.is_dir() && !p.file_name().is_some_and(|n| TRUTH_FOLDERS.iter().any(|f| n == *f)))
        {
            scenes.extend(load_scene(&sub)?);
        }
        if scenes.len() == before {
            return Err(SceneError::Empty(d.display().to_string()));
        }
    }
    Ok(scenes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_found_in_each_layout() {
        let root = std::env::temp_dir().join(format!("terrain_scenes_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let frame = |p: &Path| image::RgbImage::from_pixel(4, 2, image::Rgb([9, 9, 9])).save(p).unwrap();
        let mask = |p: &Path, v: u8| image::GrayImage::from_pixel(4, 2, image::Luma([v])).save(p).unwrap();
        // Polygons and a mask beside the frames; a frame without truth is passed over.
        let a = root.join("a");
        std::fs::create_dir_all(&a).unwrap();
        frame(&a.join("f1.png"));
        std::fs::write(a.join("f1.truth"), "size 4 2\n2 0,0 4,0 4,2 0,2\n").unwrap();
        frame(&a.join("f2.png"));
        mask(&a.join("f2_truth.png"), 1);
        frame(&a.join("untruthed.png"));
        // images/ and gt/.
        let b = root.join("b");
        std::fs::create_dir_all(b.join("images")).unwrap();
        std::fs::create_dir_all(b.join("gt")).unwrap();
        frame(&b.join("images/x.png"));
        mask(&b.join("gt/x.png"), 7);
        let scenes = load(std::slice::from_ref(&root)).unwrap();
        let names: Vec<(String, Vec<String>)> =
            scenes.iter().map(|s| (s.name.clone(), s.frames.iter().map(|f| f.name.clone()).collect())).collect();
        assert_eq!(names, vec![("a".into(), vec!["f1".into(), "f2".into()]), ("b".into(), vec!["x".into()])]);
        assert_eq!(
            (scenes[0].frames[0].truth[0], scenes[0].frames[1].truth[0], scenes[1].frames[0].truth[0]),
            (2, 1, 7)
        );
        // A truth of another size is refused, naming both.
        mask(&b.join("gt/x.png"), 7);
        image::GrayImage::from_pixel(3, 2, image::Luma([1])).save(b.join("gt/x.png")).unwrap();
        let e = load(std::slice::from_ref(&b)).err().unwrap().to_string();
        assert!(e.contains("is (4, 2) but its truth (3, 2)"), "{e}");
        assert!(load(&[root.join("a/nothing")]).is_err());
        std::fs::remove_dir_all(&root).ok();
    }
}

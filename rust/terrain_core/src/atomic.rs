//! The project's one way to put a file on disk. Everything a person, rviz, roslaunch or a later
//! run reads (models, weights, label sets, PNG overlays, JSON summaries, benchmark tables) is
//! written to a temporary file beside it, flushed, and renamed over the target: a reader, or a
//! crash half-way, sees the old file or the new one, never half of one.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary name for `path`: `.<file name>.<pid>.tmp` in the same folder (a rename is only
/// atomic within one file system; the pid keeps two processes writing one file apart).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` atomically. Errors name the file; on an error no temporary file is
/// left behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_path(path);
    let named = |e: std::io::Error, p: &Path| std::io::Error::new(e.kind(), format!("{}: {e}", p.display()));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(named(e, &tmp));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        named(e, path)
    })
}

/// Encodes `img` as PNG and writes it atomically.
pub fn save_png_atomic<P, C>(img: &image::ImageBuffer<P, C>, path: &Path) -> std::io::Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| std::io::Error::other(format!("{}: {e}", path.display())))?;
    write_atomic(path, png.get_ref())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("terrain_atomic_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn replaces_the_file_and_leaves_nothing_else() {
        let d = dir("replace");
        let p = d.join("summary.json");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new, longer").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new, longer");
        assert_eq!(names(&d), ["summary.json"]);
        let img = image::RgbImage::from_pixel(3, 2, image::Rgb([10, 20, 30]));
        save_png_atomic(&img, &d.join("overlay.png")).unwrap();
        assert_eq!(image::open(d.join("overlay.png")).unwrap().to_rgb8(), img);
        assert_eq!(names(&d), ["overlay.png", "summary.json"]);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_names_the_path_and_leaves_no_temp() {
        let d = dir("fail");
        // A folder where the file should go: the rename fails after the temp file is written.
        let p = d.join("model.json");
        std::fs::create_dir_all(p.join("inside")).unwrap();
        let err = write_atomic(&p, b"x").unwrap_err().to_string();
        assert!(err.contains("model.json"), "{err}");
        assert_eq!(names(&d), ["model.json"]);
        assert!(p.join("inside").is_dir(), "the old entry is untouched");
        // A folder that does not exist: the temp file cannot be made; the error names it.
        let err = write_atomic(&d.join("no/such/x.json"), b"x").unwrap_err().to_string();
        assert!(err.contains("no/such/.x.json."), "{err}");
        std::fs::remove_dir_all(&d).ok();
    }
}

//! Truth drawn as polygons, one text file per frame (`<frame>.truth` beside `<frame>.png`),
//! small enough to review in a diff and to redraw by hand:
//!
//! ```text
//! # comments run to the end of the line
//! size 640 480                      # the frame's width and height [px]
//! class 1 drivable                  # names, for people and overlays (optional)
//! 2 0,0 640,0 640,480 0,480         # CLASS then the polygon's corners x,y [px]
//! 1 0,212 640,214 640,480 0,480     # later polygons paint over earlier ones
//! 0 225,480 290,350 640,362 640,480 # class 0: not scored (ambiguous, the camera's own car)
//! ```
//!
//! A pixel takes the class of the last polygon containing its centre (x + ½, y + ½), by the
//! even-odd rule; a pixel no polygon contains is 0 (not scored).

use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub class: u8,
    /// Corners [px], in order.
    pub corners: Vec<(f64, f64)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub width: usize,
    pub height: usize,
    pub names: Vec<(u8, String)>,
    pub polygons: Vec<Polygon>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TruthError {
    #[error("{origin} line {line}: {why}")]
    Syntax { origin: String, line: usize, why: String },
    #[error("{origin}: no `size W H` line before the first polygon")]
    NoSize { origin: String },
    #[error("{0}")]
    Io(String),
}

impl Truth {
    pub fn parse(text: &str, origin: &str) -> Result<Truth, TruthError> {
        let mut size = None;
        let (mut names, mut polygons) = (Vec::new(), Vec::new());
        for (i, raw) in text.lines().enumerate() {
            let err = |why: String| TruthError::Syntax { origin: origin.into(), line: i + 1, why };
            let line = raw.split('#').next().unwrap_or("").trim();
            let mut words = line.split_whitespace();
            let Some(first) = words.next() else { continue };
            match first {
                "size" => {
                    let dims: Vec<usize> = words
                        .map(|w| w.parse().map_err(|_| err(format!("size wants two whole numbers, got {w:?}"))))
                        .collect::<Result<_, _>>()?;
                    match dims[..] {
                        [w, h] if w > 0 && h > 0 && w * h <= 1 << 26 => size = Some((w, h)),
                        _ => return Err(err(format!("size wants a width and a height, got {dims:?}"))),
                    }
                }
                "class" => {
                    let id = words
                        .next()
                        .and_then(|w| w.parse::<u8>().ok())
                        .ok_or_else(|| err("class wants an id 0-255 and a name".into()))?;
                    names.push((id, words.collect::<Vec<_>>().join(" ")));
                }
                class => {
                    let class: u8 = class
                        .parse()
                        .map_err(|_| err(format!("expected `size`, `class` or a class id, got {class:?}")))?;
                    size.ok_or_else(|| TruthError::NoSize { origin: origin.into() })?;
                    let corners = words
                        .map(|w| {
                            let (x, y) = w.split_once(',').ok_or_else(|| err(format!("corner {w:?} is not x,y")))?;
                            let (x, y): (f64, f64) = (
                                x.parse().map_err(|_| err(format!("bad x in {w:?}")))?,
                                y.parse().map_err(|_| err(format!("bad y in {w:?}")))?,
                            );
                            if x.is_finite() && y.is_finite() {
                                Ok((x, y))
                            } else {
                                Err(err(format!("corner {w:?} is not finite")))
                            }
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    if corners.len() < 3 {
                        return Err(err(format!("a polygon needs 3 corners or more, got {}", corners.len())));
                    }
                    polygons.push(Polygon { class, corners });
                }
            }
        }
        let (width, height) = size.ok_or_else(|| TruthError::NoSize { origin: origin.into() })?;
        Ok(Truth { width, height, names, polygons })
    }

    pub fn load(path: &Path) -> Result<Truth, TruthError> {
        let text = std::fs::read_to_string(path).map_err(|e| TruthError::Io(format!("{}: {e}", path.display())))?;
        Truth::parse(&text, &path.display().to_string())
    }

    /// Class id per pixel, row-major (0 where no polygon is).
    pub fn rasterise(&self) -> Vec<u8> {
        let (w, h) = (self.width, self.height);
        let mut mask = vec![0u8; w * h];
        let mut crossings = Vec::new();
        for p in &self.polygons {
            let n = p.corners.len();
            for y in 0..h {
                let cy = y as f64 + 0.5;
                // Where the polygon's edges cross this row's centre line, left to right.
                crossings.clear();
                for i in 0..n {
                    let ((x0, y0), (x1, y1)) = (p.corners[i], p.corners[(i + 1) % n]);
                    if (y0 <= cy && cy < y1) || (y1 <= cy && cy < y0) {
                        crossings.push(x0 + (cy - y0) * (x1 - x0) / (y1 - y0));
                    }
                }
                crossings.sort_by(f64::total_cmp);
                for pair in crossings.chunks_exact(2) {
                    // Pixel centres strictly between an entry and its exit.
                    let from = (pair[0] - 0.5).ceil().max(0.0) as usize;
                    let to = ((pair[1] - 0.5).ceil().max(0.0) as usize).min(w);
                    mask[y * w + from.min(w)..y * w + to].iter_mut().for_each(|m| *m = p.class);
                }
            }
        }
        mask
    }
}

/// The frame tinted by its truth (green 1, red 2, grey 0, other classes blue) with the class
/// boundaries in yellow: what a person looks at to check the polygons.
pub fn overlay(rgb: &[u8], truth: &[u8], width: usize) -> Vec<u8> {
    let mut out = rgb.to_vec();
    let height = truth.len() / width.max(1);
    for (k, px) in out.chunks_exact_mut(3).enumerate() {
        let (x, y) = (k % width, k / width);
        let edge = (x + 1 < width && truth[k] != truth[k + 1]) || (y + 1 < height && truth[k] != truth[k + width]);
        let tint: [u16; 3] = if edge {
            [255, 255, 0]
        } else {
            match truth[k] {
                0 => [128, 128, 128],
                1 => [40, 220, 60],
                2 => [240, 30, 30],
                _ => [40, 90, 240],
            }
        };
        for c in 0..3 {
            px[c] = if edge { tint[c] as u8 } else { ((px[c] as u16 * 11 + tint[c] * 9) / 20) as u8 };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygons_paint_in_order_by_pixel_centres() {
        let t = Truth::parse(
            "size 8 4 # tiny\nclass 1 road\n2 0,0 8,0 8,4 0,4\n1 2,1 6,1 6,3 2,3\n0 5,0 8,0 8,1 5,1\n",
            "t",
        )
        .unwrap();
        assert_eq!((t.width, t.height, t.names.clone()), (8, 4, vec![(1, "road".to_string())]));
        let m = t.rasterise();
        #[rustfmt::skip]
        let want = [
            2, 2, 2, 2, 2, 0, 0, 0,
            2, 2, 1, 1, 1, 1, 2, 2,
            2, 2, 1, 1, 1, 1, 2, 2,
            2, 2, 2, 2, 2, 2, 2, 2,
        ];
        assert_eq!(m, want);
        // A triangle: a centre exactly on the slanted edge's far side is out, inside is in.
        let t = Truth::parse("size 4 4\n1 0,0 4,0 0,4", "tri").unwrap();
        assert_eq!(t.rasterise(), [1, 1, 1, 0, 1, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn mistakes_are_named_with_their_line() {
        let e = |s: &str| Truth::parse(s, "f.truth").unwrap_err().to_string();
        assert_eq!(e("1 0,0 1,0 1,1"), "f.truth: no `size W H` line before the first polygon");
        assert_eq!(e("size 4 4\n1 0,0 1,0"), "f.truth line 2: a polygon needs 3 corners or more, got 2");
        assert_eq!(e("size 4 4\n\n1 0,0 1;0 1,1"), "f.truth line 3: corner \"1;0\" is not x,y");
        assert_eq!(e("size 4\n"), "f.truth line 1: size wants a width and a height, got [4]");
        assert_eq!(
            e("size 4 4\nroad 0,0 1,0 1,1"),
            "f.truth line 2: expected `size`, `class` or a class id, got \"road\""
        );
        assert_eq!(e("size 4 4\n1 0,0 nan,0 1,1"), "f.truth line 2: corner \"nan,0\" is not finite");
    }
}

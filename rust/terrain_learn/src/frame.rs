//! One frame as the head sees it: the backbone's feature grid and, for the regions recipe, the
//! frame's superpixels with a descriptor each. Built once per frame; training (strokes to
//! samples) and labelling both read it, so the two always describe a pixel the same way.

use crate::colour::lightness_gradient;
use crate::recipe::{Recipe, RegionRecipe, COLOUR_DIM};
use crate::superpixels::{segment, Superpixels};
use rayon::prelude::*;
use terrain_features::backbone::FeatureGrid;

pub struct FrameFeatures {
    pub width: usize,
    pub height: usize,
    /// The frame's pixels (interleaved RGB), so it can be described under another recipe.
    pub rgb: Vec<u8>,
    pub grid: FeatureGrid,
    /// Present for the regions recipe.
    pub regions: Option<Regions>,
}

/// A frame's superpixels and what describes each.
#[derive(Clone)]
pub struct Regions {
    pub recipe: RegionRecipe,
    pub superpixels: Superpixels,
    /// Per segment: the backbone's features averaged over its pixels, then [`COLOUR_DIM`]
    /// colour and texture values, then its mean row (0 top … 1 bottom of the frame).
    pub descriptors: Vec<f32>,
    pub dim: usize,
    /// Working pixels per segment.
    pub size: Vec<f32>,
    /// Mean CIELAB per segment.
    pub mean_lab: Vec<[f32; 3]>,
    /// Touching segment pairs (a < b) and the length of their shared boundary [working px].
    pub edges: Vec<(u32, u32, f32)>,
}

impl FrameFeatures {
    /// The frame under `recipe`: `grid` is the backbone's over `rgb` (interleaved,
    /// `width` × `height`).
    pub fn new(recipe: &Recipe, grid: FeatureGrid, rgb: &[u8], width: usize, height: usize) -> FrameFeatures {
        let regions = match recipe {
            Recipe::Pixels => None,
            Recipe::Regions(r) => Some(Regions::new(r, &grid, rgb, width, height)),
        };
        FrameFeatures { width, height, rgb: rgb.to_vec(), grid, regions }
    }

    /// The frame's regions under `recipe`: its own when they were built so, else built now.
    pub fn regions_for(&self, recipe: &RegionRecipe) -> std::borrow::Cow<'_, Regions> {
        match &self.regions {
            Some(r) if r.recipe == *recipe => std::borrow::Cow::Borrowed(r),
            _ => std::borrow::Cow::Owned(Regions::new(recipe, &self.grid, &self.rgb, self.width, self.height)),
        }
    }

    /// `backbone`'s features over `rgb`, described under `recipe`: the same frame as
    /// [`FrameFeatures::new`] on the backbone's grid. The superpixels do not depend on the
    /// features, so for the regions recipe they are segmented while the backbone runs (on
    /// another thread of the pool where there is one): SLIC's serial parts then fill the gaps
    /// the network's parallel layers leave instead of waiting for them.
    pub fn describe(
        backbone: &dyn terrain_features::backbone::Backbone,
        recipe: &Recipe,
        rgb: &[u8],
        width: usize,
        height: usize,
    ) -> FrameFeatures {
        let regions = match recipe {
            Recipe::Pixels => {
                return FrameFeatures::new(recipe, backbone.features(rgb, width, height), rgb, width, height)
            }
            Recipe::Regions(r) => r,
        };
        let (grid, segmented) =
            rayon::join(|| backbone.features(rgb, width, height), || Segmented::new(regions, rgb, width, height));
        let regions = Some(Regions::from_segments(regions, segmented, &grid));
        FrameFeatures { width, height, rgb: rgb.to_vec(), grid, regions }
    }

    /// The recipe it was built for.
    pub fn recipe(&self) -> Recipe {
        self.regions.as_ref().map_or(Recipe::Pixels, |r| Recipe::Regions(r.recipe))
    }

    /// Descriptor dimension: what a head on these frames takes.
    pub fn dim(&self) -> usize {
        self.regions.as_ref().map_or(self.grid.dim, |r| r.dim)
    }

    /// The descriptor of one pixel (u, v): the backbone feature there (bilinear), and for the
    /// regions recipe its segment's colour values and its own row.
    pub fn pixel_descriptor(&self, u: usize, v: usize, out: &mut Vec<f32>) {
        self.grid.at_pixel(u as f32, v as f32, out);
        if let Some(r) = &self.regions {
            let s = r.superpixels.at(u, v) as usize;
            let colour = &r.descriptor(s)[self.grid.dim..self.grid.dim + COLOUR_DIM];
            out.extend_from_slice(colour);
            out.push(row_position(v as f32, self.height));
        }
    }
}

/// A frame row as the position value: 0 at the top edge, 1 at the bottom.
fn row_position(v: f32, height: usize) -> f32 {
    (v + 0.5) / height.max(1) as f32
}

/// What a frame's regions take from its pixels alone, before the backbone's features are
/// pooled into them: its superpixels, their colour moments and which of them touch.
struct Segmented {
    superpixels: Superpixels,
    /// Per segment: the sums of CIELAB L, a, b and the lightness gradient, of their squares,
    /// of the row position, and the pixel count.
    moments: Vec<[f64; 10]>,
    edges: Vec<(u32, u32, f32)>,
}

impl Segmented {
    /// `rgb` (interleaved, `width` × `height`) segmented under `recipe`.
    fn new(recipe: &RegionRecipe, rgb: &[u8], width: usize, height: usize) -> Segmented {
        let (sp, lab) = segment(rgb, width, height, &recipe.slic);
        let (w, f) = (sp.width, sp.factor);
        let grad = lightness_gradient(&lab, w, sp.height);
        // Colour moments and rows per segment.
        let mut moments = vec![[0.0f64; 10]; sp.count];
        for (y, row) in sp.label.chunks_exact(w).enumerate() {
            let position = row_position((y * f) as f32 + (f as f32 - 1.0) / 2.0, height) as f64;
            for (x, &l) in row.iter().enumerate() {
                let (k, m) = (y * w + x, &mut moments[l as usize]);
                let vals = [lab[3 * k], lab[3 * k + 1], lab[3 * k + 2], grad[k]];
                for (i, v) in vals.iter().enumerate() {
                    m[i] += *v as f64;
                    m[4 + i] += (*v as f64) * (*v as f64);
                }
                m[8] += position;
                m[9] += 1.0;
            }
        }
        Segmented { edges: touching(&sp), superpixels: sp, moments }
    }
}

impl Regions {
    fn new(recipe: &RegionRecipe, grid: &FeatureGrid, rgb: &[u8], width: usize, height: usize) -> Regions {
        Regions::from_segments(recipe, Segmented::new(recipe, rgb, width, height), grid)
    }

    /// The regions of a segmented frame, the backbone's features (`grid`) pooled per segment.
    fn from_segments(recipe: &RegionRecipe, segmented: Segmented, grid: &FeatureGrid) -> Regions {
        let Segmented { superpixels: sp, moments, edges } = segmented;
        let (w, h, f) = (sp.width, sp.height, sp.factor);
        let n = sp.count;
        let cnn = grid.dim;
        let dim = cnn + COLOUR_DIM + 1;
        // Backbone features pooled per segment: each working pixel takes its nearest cell's
        // features, and a segment's descriptor is summed cell by cell in ascending cell order,
        // each cell weighted by its share of the segment's pixels, segments in parallel.
        let cell_of = |p: usize, n: usize| {
            ((((p * f) as f32 + (f as f32 - 1.0) / 2.0 - grid.offset) / grid.stride as f32).round().max(0.0) as usize)
                .min(n - 1)
        };
        // Columns (and rows) go to cells in order, so a cell's working pixels form a rectangle:
        // a run of columns by a run of rows.
        let spans = |len: usize, cells: usize, scale: usize| -> Vec<(u32, std::ops::Range<usize>)> {
            let mut spans: Vec<(u32, std::ops::Range<usize>)> = Vec::new();
            for p in 0..len {
                let c = (cell_of(p, cells) * scale) as u32;
                match spans.last_mut() {
                    Some((last, r)) if *last == c => r.end = p + 1,
                    _ => spans.push((c, p..p + 1)),
                }
            }
            spans
        };
        let (cols, rows) = (spans(w, grid.cols, 1), spans(h, grid.rows, grid.cols));
        // Each segment's (cell, pixels) runs, in a slice of its own as long as its pixel count:
        // the cells are visited in ascending order, so each segment's runs come out sorted.
        let mut starts = vec![0usize; n + 1];
        for &l in &sp.label {
            starts[l as usize + 1] += 1;
        }
        for s in 0..n {
            starts[s + 1] += starts[s];
        }
        let mut runs = vec![(0u32, 0u32); sp.label.len()];
        let mut ends = starts[..n].to_vec();
        for (row, ys) in &rows {
            for (col, xs) in &cols {
                let cell = row + col;
                for y in ys.clone() {
                    for &l in &sp.label[y * w + xs.start..y * w + xs.end] {
                        let (l, end) = (l as usize, &mut ends[l as usize]);
                        match runs[starts[l]..*end].last_mut() {
                            Some((c, k)) if *c == cell => *k += 1,
                            _ => {
                                runs[*end] = (cell, 1);
                                *end += 1;
                            }
                        }
                    }
                }
            }
        }
        let mut descriptors = vec![0.0f32; n * dim];
        descriptors.par_chunks_mut(dim).enumerate().for_each(|(s, out)| {
            let m = &moments[s];
            let count = m[9].max(1.0);
            let (feat, rest) = out.split_at_mut(cnn);
            let runs = &runs[starts[s]..ends[s]];
            for (i, &(c, k)) in runs.iter().enumerate() {
                // The next run's cell is asked for from memory while this one is summed: the
                // grid (12 MB at 640x480) is far bigger than the caches and a segment's cells
                // lie on several of its rows, so each cell's first line was a wait.
                if let Some(&(next, _)) = runs.get(i + 1) {
                    prefetch(&grid.data[next as usize * cnn..(next as usize + 1) * cnn]);
                }
                let (c, wgt) = (c as usize, k as f32 / count as f32);
                feat.iter_mut().zip(&grid.data[c * cnn..(c + 1) * cnn]).for_each(|(o, v)| *o += wgt * v);
            }
            for i in 0..4 {
                let mean = m[i] / count;
                rest[i] = mean as f32;
                rest[4 + i] = (m[4 + i] / count - mean * mean).max(0.0).sqrt() as f32;
            }
            rest[COLOUR_DIM] = (m[8] / count) as f32;
        });
        let size: Vec<f32> = moments.iter().map(|m| m[9] as f32).collect();
        let mean_lab = moments.iter().map(|m| std::array::from_fn(|i| (m[i] / m[9].max(1.0)) as f32)).collect();
        Regions { recipe: *recipe, edges, superpixels: sp, descriptors, dim, size, mean_lab }
    }

    pub fn count(&self) -> usize {
        self.superpixels.count
    }

    pub fn descriptor(&self, s: usize) -> &[f32] {
        &self.descriptors[s * self.dim..(s + 1) * self.dim]
    }
}

/// Asks for `v`'s cache lines ahead of their use (a hint: no effect on any value).
#[inline(always)]
fn prefetch(v: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for line in v.chunks(16) {
        // SAFETY: a prefetch reads nothing into the program and cannot fault; the address is
        // that of a live slice.
        unsafe { std::arch::x86_64::_mm_prefetch(line.as_ptr().cast(), std::arch::x86_64::_MM_HINT_T0) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// Segment pairs that share a boundary, with its length in working-pixel sides, in ascending
/// order of the pair.
///
/// Each segment keeps a short list of the higher-numbered segments it touches, searched
/// linearly (a segment touches a handful), and the lists are sorted at the end: no sort of
/// every boundary pixel pair. Along a horizontal boundary the same pair repeats pixel after
/// pixel, so the pair just counted is checked first.
fn touching(sp: &Superpixels) -> Vec<(u32, u32, f32)> {
    let (w, h) = (sp.width, sp.height);
    let mut near: Vec<Vec<(u32, u32)>> = vec![Vec::new(); sp.count];
    let mut last = (u32::MAX, u32::MAX, usize::MAX);
    let mut add = |a: u32, b: u32| {
        if a == b {
            return;
        }
        let (a, b) = (a.min(b), a.max(b));
        let list = &mut near[a as usize];
        if (last.0, last.1) == (a, b) {
            list[last.2].1 += 1;
            return;
        }
        let at = match list.iter().position(|e| e.0 == b) {
            Some(at) => at,
            None => {
                list.push((b, 0));
                list.len() - 1
            }
        };
        list[at].1 += 1;
        last = (a, b, at);
    };
    for y in 0..h {
        let row = &sp.label[y * w..(y + 1) * w];
        for x in 1..w {
            add(row[x - 1], row[x]);
        }
        if y + 1 < h {
            for (&a, &b) in row.iter().zip(&sp.label[(y + 1) * w..(y + 2) * w]) {
                add(a, b);
            }
        }
    }
    let mut edges = Vec::with_capacity(near.iter().map(Vec::len).sum());
    for (a, mut list) in near.into_iter().enumerate() {
        list.sort_unstable();
        edges.extend(list.into_iter().map(|(b, n)| (a as u32, b, n as f32)));
    }
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid whose one feature is the cell's index (row-major), so that a segment's pooled
    /// value tells which cells, each with what weight, went into it.
    fn cell_grid(w: usize, h: usize) -> FeatureGrid {
        let (rows, cols) = (h / 4, w / 4);
        FeatureGrid { rows, cols, dim: 1, stride: 4, offset: 1.5, data: (0..rows * cols).map(|k| k as f32).collect() }
    }

    #[test]
    fn descriptors_pool_the_segment_and_pixels_share_their_segments_colour() {
        // Left half dark, right half bright: no segment crosses the middle.
        let (w, h) = (64, 48);
        let rgb: Vec<u8> =
            (0..w * h).flat_map(|i| if i % w < w / 2 { [20u8, 20, 20] } else { [220u8, 220, 220] }).collect();
        let recipe = Recipe::Regions(RegionRecipe {
            slic: crate::superpixels::SlicParams { segments: 12, ..Default::default() },
            ..Default::default()
        });
        let f = FrameFeatures::new(&recipe, cell_grid(w, h), &rgb, w, h);
        let r = f.regions.as_ref().unwrap();
        assert_eq!((f.dim(), r.dim), (1 + COLOUR_DIM + 1, 10));
        assert_eq!(r.size.iter().sum::<f32>() as usize, w * h);
        for s in 0..r.count() {
            let d = r.descriptor(s);
            let members: Vec<usize> = (0..w * h).filter(|&k| r.superpixels.label[k] == s as u32).collect();
            // Its backbone value: the mean of its pixels' nearest cells' indices.
            let cell = |p: usize, n: usize| ((p as f32 - 1.5) / 4.0).round().clamp(0.0, (n - 1) as f32);
            let want = members.iter().map(|&k| cell(k / w, h / 4) * (w / 4) as f32 + cell(k % w, w / 4)).sum::<f32>()
                / members.len() as f32;
            assert!((d[0] - want).abs() < 1e-5 * want.max(1.0), "segment {s}: {} vs {want}", d[0]);
            // Flat colour: no spread; lightness dark or bright by side.
            let left = members[0] % w < w / 2;
            assert!(if left { d[1] < 10.0 } else { d[1] > 85.0 }, "{d:?}");
            assert!(d[5] < 1e-3, "flat colour has no spread: {d:?}");
            let row = members.iter().map(|&k| ((k / w) as f32 + 0.5) / h as f32).sum::<f32>() / members.len() as f32;
            assert!((d[COLOUR_DIM + 1] - row).abs() < 1e-4);
        }
        // A pixel: its own bilinear feature and row, its segment's colour.
        let mut p = Vec::new();
        f.pixel_descriptor(40, 10, &mut p);
        let s = r.superpixels.at(40, 10) as usize;
        assert_eq!(p.len(), f.dim());
        assert_eq!(&p[1..1 + COLOUR_DIM], &r.descriptor(s)[1..1 + COLOUR_DIM]);
        assert!((p[COLOUR_DIM + 1] - 10.5 / 48.0).abs() < 1e-6);
        // Every touching pair once, and only touching ones.
        assert!(r.edges.windows(2).all(|e| (e[0].0, e[0].1) < (e[1].0, e[1].1)));
        assert!(r.edges.iter().all(|e| e.0 < e.1 && e.2 >= 1.0));
    }

    #[test]
    fn touching_pairs_are_every_boundary_pixel_pair_counted() {
        // Labels in blocks with ragged edges and a few isolated pixels, as SLIC leaves them.
        let (w, h, count) = (37, 23, 29u32);
        let label: Vec<u32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (x * 7 + y * 13) % 41 == 0 {
                    ((x * 3 + y) % count as usize) as u32
                } else {
                    (((x + (y % 3)) / 6 + (y / 5) * 7) % count as usize) as u32
                }
            })
            .collect();
        let sp = Superpixels { width: w, height: h, factor: 1, label, count: count as usize };
        // Every pair of side-by-side and stacked pixels in different segments, counted by sorting.
        let mut keys = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let a = sp.label[y * w + x];
                let next =
                    [(x + 1 < w).then(|| sp.label[y * w + x + 1]), (y + 1 < h).then(|| sp.label[(y + 1) * w + x])];
                keys.extend(next.into_iter().flatten().filter(|&b| b != a).map(|b| (a.min(b), a.max(b))));
            }
        }
        keys.sort_unstable();
        let mut want: Vec<(u32, u32, f32)> = Vec::new();
        for (a, b) in keys {
            match want.last_mut() {
                Some(e) if (e.0, e.1) == (a, b) => e.2 += 1.0,
                _ => want.push((a, b, 1.0)),
            }
        }
        assert!(want.len() > 60 && want.iter().any(|e| e.2 > 5.0), "{want:?}");
        assert_eq!(touching(&sp), want);
    }

    #[test]
    fn the_pixel_recipe_keeps_the_grid_alone() {
        let (w, h) = (32, 16);
        let f = FrameFeatures::new(&Recipe::Pixels, cell_grid(w, h), &vec![0u8; w * h * 3], w, h);
        assert!(f.regions.is_none());
        assert_eq!((f.dim(), f.recipe()), (1, Recipe::Pixels));
        let mut p = Vec::new();
        f.pixel_descriptor(5, 5, &mut p);
        assert_eq!(p.len(), 1);
    }
}

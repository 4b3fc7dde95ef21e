//! SLIC superpixels (Achanta et al., "SLIC Superpixels Compared to State-of-the-Art Superpixel
//! Methods", TPAMI 2012): k-means over CIELAB colour and position, each pixel comparing itself
//! with the centres of its own and the eight neighbouring grid cells, then every segment made
//! one connected piece. Segments follow image edges, so labels pooled over them do too (as Wild
//! Visual Navigation, STEPP and TARTS pool ConvNet features over SLIC segments).
//!
//! The frame is first box-shrunk to about `work_width` pixels wide: segments of a few hundred
//! pixels do not need every pixel, and it keeps segmentation a few milliseconds a frame.

use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlicParams {
    /// Segments wanted over the frame (SLIC's K).
    pub segments: usize,
    /// Weight of position against colour (SLIC's m; 10 is usual for CIELAB).
    pub compactness: f32,
    pub iterations: usize,
    /// The frame is shrunk by a whole factor to at most about this width first [px].
    pub work_width: usize,
}

impl Default for SlicParams {
    fn default() -> Self {
        SlicParams { segments: 800, compactness: 10.0, iterations: 5, work_width: 320 }
    }
}

/// A segmentation on the working grid: `factor` frame pixels a side per working pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Superpixels {
    pub width: usize,
    pub height: usize,
    pub factor: usize,
    /// Segment id per working pixel, 0..count.
    pub label: Vec<u32>,
    pub count: usize,
}

impl Superpixels {
    /// The working pixel a frame pixel lies in (the shrink drops a partial last block, which
    /// belongs to the last working row or column).
    pub fn work_pixel(&self, u: usize, v: usize) -> usize {
        (v / self.factor).min(self.height - 1) * self.width + (u / self.factor).min(self.width - 1)
    }

    /// Segment of frame pixel (u, v).
    pub fn at(&self, u: usize, v: usize) -> u32 {
        self.label[self.work_pixel(u, v)]
    }
}

/// The whole shrink factor that brings `width` to at most about `work_width`.
pub fn work_factor(width: usize, work_width: usize) -> usize {
    (width as f64 / work_width.max(1) as f64).round().max(1.0) as usize
}

/// SLIC on a CIELAB image (3 floats per pixel, `width` × `height`).
pub fn slic(lab: &[f32], width: usize, height: usize, p: &SlicParams) -> Vec<u32> {
    let n = width * height;
    if n == 0 {
        return Vec::new();
    }
    let step = ((n as f64 / p.segments.max(1) as f64).sqrt()).max(1.0);
    let (gx, gy) = (((width as f64 / step).round() as usize).max(1), ((height as f64 / step).round() as usize).max(1));
    let (sx, sy) = (width as f64 / gx as f64, height as f64 / gy as f64);
    let px = |x: usize, y: usize| &lab[3 * (y * width + x)..3 * (y * width + x) + 3];
    // Centres (L, a, b, x, y) on the grid, each moved to the lowest-gradient pixel of its 3×3
    // neighbourhood so it does not start on an edge.
    let grad = |x: usize, y: usize| {
        let (xl, xr, yu, yd) =
            (x.saturating_sub(1), (x + 1).min(width - 1), y.saturating_sub(1), (y + 1).min(height - 1));
        let d = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(a, b)| (a - b) * (a - b)).sum::<f32>();
        d(px(xr, y), px(xl, y)) + d(px(x, yd), px(x, yu))
    };
    let mut centres: Vec<[f32; 5]> = (0..gx * gy)
        .map(|k| {
            let (cx, cy) = ((((k % gx) as f64 + 0.5) * sx) as usize, (((k / gx) as f64 + 0.5) * sy) as usize);
            let (cx, cy) = (cx.min(width - 1), cy.min(height - 1));
            let mut best = (grad(cx, cy), cx, cy);
            for y in cy.saturating_sub(1)..=(cy + 1).min(height - 1) {
                for x in cx.saturating_sub(1)..=(cx + 1).min(width - 1) {
                    let g = grad(x, y);
                    if g < best.0 {
                        best = (g, x, y);
                    }
                }
            }
            let c = px(best.1, best.2);
            [c[0], c[1], c[2], best.1 as f32, best.2 as f32]
        })
        .collect();
    let spatial = (p.compactness as f64 / step).powi(2) as f32;
    // Each pixel compares itself with the centres of its grid cell and the eight around it.
    let cell_of = |v: usize, size: f64, n: usize| ((v as f64 / size) as usize).min(n - 1);
    // Each column's grid column, padded by a register's worth (as the colour planes) so that a
    // row's last vector of pixels may read past its end.
    let col_cells: Vec<u32> = (0..width).map(|x| cell_of(x, sx, gx) as u32).chain([0; LANES]).collect();
    let planes: [Vec<f32>; 3] =
        std::array::from_fn(|k| lab.iter().skip(k).step_by(3).copied().chain([0.0; LANES]).collect());
    let mut label = vec![0u32; n];
    for _ in 0..p.iterations.max(1) {
        let grid = Grid { centres: &centres, gx, gy, spatial };
        label.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
            let colour = [&planes[0][y * width..], &planes[1][y * width..], &planes[2][y * width..]];
            assign_row(row, colour, y as f32, cell_of(y, sy, gy), &col_cells, &grid);
        });
        // Centre updates: per block of rows in parallel, summed in block order (the same
        // segmentation whatever the number of threads). A block's pixels belong to the few
        // centres around its rows: its sums cover only the span of centre ids it holds (the
        // others would add zeros, which change no sum).
        let partial: Vec<(usize, Vec<[f64; 6]>)> = label
            .par_chunks(width * 16)
            .enumerate()
            .map(|(b, rows)| {
                let (lo, hi) = rows.iter().fold((u32::MAX, 0), |(lo, hi), &l| (lo.min(l), hi.max(l)));
                let lo = lo as usize;
                let mut s = vec![[0.0f64; 6]; hi as usize + 1 - lo];
                // Row by row, in scan order: no division per pixel for its place. A run of one
                // segment's pixels is summed in registers and stored once: the same adds in the
                // same order, without each waiting on the store of the one before.
                for (r, row) in rows.chunks(width).enumerate() {
                    let y = b * 16 + r;
                    let line = &lab[3 * y * width..3 * (y + 1) * width];
                    let mut x = 0;
                    while x < width {
                        let l = row[x];
                        let t = &mut s[l as usize - lo];
                        let mut acc = *t;
                        while x < width && row[x] == l {
                            let c = &line[3 * x..3 * x + 3];
                            acc[0] += c[0] as f64;
                            acc[1] += c[1] as f64;
                            acc[2] += c[2] as f64;
                            acc[3] += x as f64;
                            acc[4] += y as f64;
                            acc[5] += 1.0;
                            x += 1;
                        }
                        *t = acc;
                    }
                }
                (lo, s)
            })
            .collect();
        let mut sums = vec![[0.0f64; 6]; centres.len()];
        for (lo, part) in partial {
            for (s, p) in sums[lo..].iter_mut().zip(part) {
                for k in 0..6 {
                    s[k] += p[k];
                }
            }
        }
        for (c, s) in centres.iter_mut().zip(&sums) {
            if s[5] > 0.0 {
                *c = std::array::from_fn(|k| (s[k] / s[5]) as f32);
            }
        }
    }
    connect(&label, width, height, ((step * step) / 4.0) as usize)
}

/// The centres of one iteration on their grid, and the weight of position in the distance.
struct Grid<'a> {
    /// Per grid cell, row-major: its centre's L, a, b, x, y.
    centres: &'a [[f32; 5]],
    gx: usize,
    gy: usize,
    spatial: f32,
}

/// Pixels a vector of the AVX2 variant assigns at once (and what the padded inputs allow for).
const LANES: usize = 8;

impl Grid<'_> {
    /// The grid rows a pixel of grid row `cy` compares itself with: its own and those either
    /// side, within the grid.
    fn rows(&self, cy: usize) -> std::ops::RangeInclusive<usize> {
        cy.saturating_sub(1)..=(cy + 1).min(self.gy - 1)
    }

    /// The grid columns for the pixels of grid columns `lo..=hi`.
    fn columns(&self, lo: usize, hi: usize) -> std::ops::RangeInclusive<usize> {
        lo.saturating_sub(1)..=(hi + 1).min(self.gx - 1)
    }

    /// SLIC's distance from a pixel (`lab` colour, at `x`, `y`) to centre `m`:
    /// |Δlab|² + spatial·|Δxy|², separate multiplies and adds in this order (the vector variant
    /// computes the same, lane by lane).
    #[inline(always)]
    fn distance(&self, m: &[f32; 5], lab: [f32; 3], x: f32, y: f32) -> f32 {
        let (dl, da, db) = (lab[0] - m[0], lab[1] - m[1], lab[2] - m[2]);
        let (dx, dy) = (x - m[3], y - m[4]);
        (dl * dl + da * da + db * db) + self.spatial * (dx * dx + dy * dy)
    }
}

/// One row's SLIC assignment (grid row `cy`, `colour`: the row's L, a and b planes, each read
/// up to [`LANES`] − 1 values past the row; `col_cells`: each column's grid column, likewise):
/// each pixel to the nearest of the centres of its grid cell and the eight around it, by
/// |Δlab|² + spatial·|Δxy|², the first of equals in scan order (grid rows, then columns)
/// winning.
fn assign_row(row: &mut [u32], colour: [&[f32]; 3], y: f32, cy: usize, col_cells: &[u32], grid: &Grid) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { assign_row_avx2(row, colour, y, cy, col_cells, grid) };
        }
    }
    assign_row_body(row, colour, y, cy, col_cells, grid)
}

/// [`assign_row_body`] on AVX2, eight pixels at a time: the centres that any of them compares
/// itself with go by in scan order, each lane taking a centre only if it is one of its own nine
/// and strictly nearer than its best so far — the same first of equals as the scalar scan.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn assign_row_avx2(row: &mut [u32], colour: [&[f32]; 3], y: f32, cy: usize, col_cells: &[u32], grid: &Grid) {
    use std::arch::x86_64::*;
    let width = row.len();
    assert!(
        colour.iter().all(|p| p.len() >= width + LANES - 1) && col_cells.len() >= width + LANES - 1,
        "the inputs are padded for the last vector"
    );
    let (spatial, far, two) = (_mm256_set1_ps(grid.spatial), _mm256_set1_ps(f32::INFINITY), _mm256_set1_epi32(2));
    let lane = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
    let mut out = [0u32; LANES];
    for x in (0..width).step_by(LANES) {
        let n = (width - x).min(LANES);
        // SAFETY: each input holds at least x + LANES values (asserted above).
        let (l, a, b, cells) = unsafe {
            (
                _mm256_loadu_ps(colour[0].as_ptr().add(x)),
                _mm256_loadu_ps(colour[1].as_ptr().add(x)),
                _mm256_loadu_ps(colour[2].as_ptr().add(x)),
                _mm256_loadu_si256(col_cells.as_ptr().add(x).cast()),
            )
        };
        let xs = _mm256_add_ps(_mm256_set1_ps(x as f32), lane);
        let (mut best, mut id) = (far, _mm256_setzero_si256());
        for j in grid.rows(cy) {
            for i in grid.columns(col_cells[x] as usize, col_cells[x + n - 1] as usize) {
                let m = &grid.centres[j * grid.gx + i];
                // One of a lane's own nine: its grid column within one of this one.
                let off = _mm256_sub_epi32(cells, _mm256_set1_epi32(i as i32));
                let mine = _mm256_cmpgt_epi32(two, _mm256_abs_epi32(off));
                let dl = _mm256_sub_ps(l, _mm256_set1_ps(m[0]));
                let da = _mm256_sub_ps(a, _mm256_set1_ps(m[1]));
                let db = _mm256_sub_ps(b, _mm256_set1_ps(m[2]));
                let dx = _mm256_sub_ps(xs, _mm256_set1_ps(m[3]));
                let dy = _mm256_set1_ps(y - m[4]);
                let colour =
                    _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dl, dl), _mm256_mul_ps(da, da)), _mm256_mul_ps(db, db));
                let place = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
                let d = _mm256_add_ps(colour, _mm256_mul_ps(spatial, place));
                let nearer = _mm256_and_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d, best), _mm256_castsi256_ps(mine));
                best = _mm256_blendv_ps(best, d, nearer);
                id = _mm256_castps_si256(_mm256_blendv_ps(
                    _mm256_castsi256_ps(id),
                    _mm256_castsi256_ps(_mm256_set1_epi32((j * grid.gx + i) as i32)),
                    nearer,
                ));
            }
        }
        // SAFETY: `out` holds LANES values.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), id) };
        row[x..x + n].copy_from_slice(&out[..n]);
    }
}

/// The plain variant. Separate multiplies and adds (no fused multiply-add) in the order of the
/// intrinsics above, so every instruction set gives the same distances, bit for bit, and so
/// the same segments.
#[inline(always)]
fn assign_row_body(row: &mut [u32], colour: [&[f32]; 3], y: f32, cy: usize, col_cells: &[u32], grid: &Grid) {
    for (x, l) in row.iter_mut().enumerate() {
        let (lab, cx) = ([colour[0][x], colour[1][x], colour[2][x]], col_cells[x] as usize);
        let mut best = (f32::INFINITY, 0u32);
        for j in grid.rows(cy) {
            for i in grid.columns(cx, cx) {
                let d = grid.distance(&grid.centres[j * grid.gx + i], lab, x as f32, y);
                if d < best.0 {
                    best = (d, (j * grid.gx + i) as u32);
                }
            }
        }
        *l = best.1;
    }
}

/// Every segment one 4-connected piece, numbered 0.. in scan order: a piece smaller than
/// `min_size` joins the segment of the piece it touches first (above or to the left, else the
/// next one found), as SLIC's post-processing does.
fn connect(label: &[u32], width: usize, height: usize, min_size: usize) -> Vec<u32> {
    const NONE: u32 = u32::MAX;
    let n = width * height;
    let mut out = vec![NONE; n];
    let mut next = 0u32;
    let mut stack = Vec::new();
    let mut piece = Vec::new();
    for start in 0..n {
        if out[start] != NONE {
            continue;
        }
        // An already numbered neighbour of the start (above, else left) adopts a small piece.
        let adopt = [start.checked_sub(width), (start % width > 0).then(|| start - 1)]
            .into_iter()
            .flatten()
            .map(|k| out[k])
            .find(|&l| l != NONE);
        piece.clear();
        stack.push(start);
        out[start] = next;
        while let Some(k) = stack.pop() {
            piece.push(k);
            let (x, y) = (k % width, k / width);
            let around = [
                (x > 0).then(|| k - 1),
                (x + 1 < width).then(|| k + 1),
                (y > 0).then(|| k - width),
                (y + 1 < height).then(|| k + width),
            ];
            for q in around.into_iter().flatten() {
                if out[q] == NONE && label[q] == label[start] {
                    out[q] = next;
                    stack.push(q);
                }
            }
        }
        match adopt {
            Some(l) if piece.len() < min_size => piece.iter().for_each(|&k| out[k] = l),
            _ => next += 1,
        }
    }
    // A small first piece had nobody to join (nothing numbered before it): it kept its own id.
    out
}

/// SLIC of an interleaved RGB frame on its working grid (see the module docs), with its
/// CIELAB working image for the colour descriptors.
pub fn segment(rgb: &[u8], width: usize, height: usize, p: &SlicParams) -> (Superpixels, Vec<f32>) {
    let factor = work_factor(width, p.work_width).min(width.max(1)).min(height.max(1));
    let (small, w, h) = if factor > 1 {
        terrain_features::backbone::shrink(rgb, width, height, factor)
    } else {
        (rgb.to_vec(), width, height)
    };
    let lab = crate::colour::lab(&small);
    let label = slic(&lab, w, h, p);
    let count = label.iter().max().map_or(0, |&m| m as usize + 1);
    (Superpixels { width: w, height: h, factor, label, count }, lab)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four flat quadrants of different colours, with a little texture.
    fn quadrants(w: usize, h: usize) -> Vec<u8> {
        (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                let n = ((x * 7 + y * 13) % 5) as u8;
                match (x < w / 2, y < h / 2) {
                    (true, true) => [200 + n, 40, 40],
                    (false, true) => [40, 200 + n, 40],
                    (true, false) => [40, 40, 200 + n],
                    (false, false) => [120 + n, 120, 120],
                }
            })
            .collect()
    }

    #[test]
    fn segments_respect_edges_are_connected_and_about_the_asked_number() {
        let (w, h) = (160, 120);
        let rgb = quadrants(w, h);
        let p = SlicParams { segments: 48, ..Default::default() };
        let (sp, _) = segment(&rgb, w, h, &p);
        assert_eq!((sp.width, sp.height, sp.factor), (w, h, 1));
        assert!((30..=70).contains(&sp.count), "{} segments for 48 asked", sp.count);
        // No segment straddles a quadrant edge.
        let quadrant = |k: usize| ((k % w) < w / 2, (k / w) < h / 2);
        let mut owner = vec![None; sp.count];
        for (k, &l) in sp.label.iter().enumerate() {
            let q = owner[l as usize].get_or_insert(quadrant(k));
            assert_eq!(*q, quadrant(k), "segment {l} crosses a colour edge at pixel {k}");
        }
        // Each segment one 4-connected piece: flood from its first pixel reaches all of it.
        for l in 0..sp.count as u32 {
            let members: Vec<usize> = (0..w * h).filter(|&k| sp.label[k] == l).collect();
            let mut seen = std::collections::HashSet::from([members[0]]);
            let mut stack = vec![members[0]];
            while let Some(k) = stack.pop() {
                for q in [k.wrapping_sub(1), k + 1, k.wrapping_sub(w), k + w] {
                    let neighbour = q < w * h && (q / w == k / w || q % w == k % w);
                    if neighbour && sp.label[q] == l && seen.insert(q) {
                        stack.push(q);
                    }
                }
            }
            assert_eq!(seen.len(), members.len(), "segment {l} is in pieces");
        }
    }

    #[test]
    fn a_large_frame_is_segmented_on_its_shrunk_grid_and_the_same_on_any_thread_count() {
        let (w, h) = (640, 480);
        let rgb = quadrants(w, h);
        let p = SlicParams::default();
        let (sp, lab) = segment(&rgb, w, h, &p);
        assert_eq!((sp.width, sp.height, sp.factor, lab.len()), (320, 240, 2, 320 * 240 * 3));
        assert_eq!(sp.at(639, 479), sp.label[320 * 240 - 1]);
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let (again, _) = one.install(|| segment(&rgb, w, h, &p));
        assert_eq!(sp, again);
    }

    #[test]
    fn every_instruction_set_assigns_as_the_scalar_scan() {
        // Centres on a coarse grid of few colours, pixels of the same few colours: many exact
        // ties, which must go to the first candidate in scan order on every path. Grid cells
        // as wide as a vector of pixels and narrower (a vector then spans several cells, each
        // lane with its own nine centres), rows a whole number of vectors long and not.
        for (gx, width, cell_px) in [(5, 40, 8), (13, 37, 3), (2, 11, 6)] {
            let gy = 3;
            let centres: Vec<[f32; 5]> = (0..gx * gy)
                .map(|k| {
                    let (i, j) = (k % gx, k / gx);
                    [(k % 3) as f32 * 10.0, 0.0, (k % 2) as f32, (i * cell_px) as f32 + 1.5, (j * 4) as f32 + 2.0]
                })
                .collect();
            let grid = Grid { centres: &centres, gx, gy, spatial: 0.3 };
            let planes: [Vec<f32>; 3] = [
                (0..width + LANES).map(|x| (x % 3) as f32 * 10.0).collect(),
                vec![0.0; width + LANES],
                (0..width + LANES).map(|x| ((x / 3) % 2) as f32).collect(),
            ];
            let colour = [&planes[0][..], &planes[1][..], &planes[2][..]];
            let col_cells: Vec<u32> = (0..width).map(|x| (x / cell_px).min(gx - 1) as u32).chain([0; LANES]).collect();
            let (mut fast, mut scalar) = (vec![0u32; width], vec![0u32; width]);
            for (y, cy) in [(0.0, 0), (4.0, 1), (6.5, 1), (11.0, 2)] {
                assign_row(&mut fast, colour, y, cy, &col_cells, &grid);
                assign_row_body(&mut scalar, colour, y, cy, &col_cells, &grid);
                assert_eq!(fast, scalar, "{gx} cells of {cell_px} px, row at y = {y}");
                let near = |x: usize, l: u32| (l as usize % gx).abs_diff(col_cells[x] as usize) <= 1;
                assert!(scalar.iter().enumerate().all(|(x, &l)| near(x, l)), "each pixel takes one of its own nine");
            }
            assert!(scalar.iter().any(|&l| l != scalar[0]), "the rows take several centres");
        }
    }

    #[test]
    fn tiny_and_empty_frames() {
        let (sp, _) = segment(&[10, 20, 30], 1, 1, &SlicParams::default());
        assert_eq!((sp.count, sp.label.clone()), (1, vec![0]));
        assert!(slic(&[], 0, 0, &SlicParams::default()).is_empty());
    }
}

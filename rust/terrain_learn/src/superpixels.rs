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
    let col_cells: Vec<usize> = (0..width).map(|x| cell_of(x, sx, gx)).collect();
    let mut label = vec![0u32; n];
    let mut near = vec![Near::default(); gx * gy];
    for _ in 0..p.iterations.max(1) {
        for (cell, nb) in near.iter_mut().enumerate() {
            nb.gather(&centres, gx, gy, cell % gx, cell / gx);
        }
        label.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
            let line = &lab[3 * y * width..3 * (y + 1) * width];
            let cells = &near[cell_of(y, sy, gy) * gx..][..gx];
            assign_row(row, line, y as f32, &col_cells, cells, spatial);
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

/// The centres a pixel of one grid cell compares itself with (its cell's and the eight
/// around it, fewer at the frame's edge), in SLIC's scan order (rows of cells, then columns),
/// laid out one array per value so the distances to all of them are computed side by side.
#[derive(Clone, Default)]
struct Near {
    l: [f32; NEAR],
    a: [f32; NEAR],
    b: [f32; NEAR],
    x: [f32; NEAR],
    y: [f32; NEAR],
    id: [u32; NEAR],
    count: usize,
}

/// Lanes per [`Near`]: nine candidates padded to a whole AVX-512 register.
const NEAR: usize = 16;

impl Near {
    /// SLIC's distance from a pixel (`lab` colour, at `x`, `y`) to candidate `q`:
    /// |Δlab|² + spatial·|Δxy|², separate multiplies and adds in this order (the vector variants
    /// compute the same, lane by lane).
    #[inline(always)]
    fn distance(&self, q: usize, lab: &[f32], x: f32, y: f32, spatial: f32) -> f32 {
        let (dl, da, db) = (lab[0] - self.l[q], lab[1] - self.a[q], lab[2] - self.b[q]);
        let (dx, dy) = (x - self.x[q], y - self.y[q]);
        (dl * dl + da * da + db * db) + spatial * (dx * dx + dy * dy)
    }

    fn gather(&mut self, centres: &[[f32; 5]], gx: usize, gy: usize, cx: usize, cy: usize) {
        self.count = 0;
        for j in cy.saturating_sub(1)..=(cy + 1).min(gy - 1) {
            for i in cx.saturating_sub(1)..=(cx + 1).min(gx - 1) {
                let (q, m) = (self.count, &centres[j * gx + i]);
                (self.l[q], self.a[q], self.b[q], self.x[q], self.y[q]) = (m[0], m[1], m[2], m[3], m[4]);
                self.id[q] = (j * gx + i) as u32;
                self.count += 1;
            }
        }
    }
}

/// One row's SLIC assignment: each pixel to its nearest candidate centre by
/// |Δlab|² + spatial·|Δxy|², the first of equals winning (the order of [`Near`]).
fn assign_row(row: &mut [u32], line: &[f32], y: f32, col_cells: &[usize], cells: &[Near], spatial: f32) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { assign_row_avx512(row, line, y, col_cells, cells, spatial) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { assign_row_avx2(row, line, y, col_cells, cells, spatial) };
        }
    }
    assign_row_body(row, line, y, col_cells, cells, spatial)
}

/// [`assign_row_body`] in AVX-512 registers, its nearest centre found without branches: the
/// lanes' minimum, then the first lane that holds it (the first of equals, as the scalar scan).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn assign_row_avx512(row: &mut [u32], line: &[f32], y: f32, col_cells: &[usize], cells: &[Near], spatial: f32) {
    use std::arch::x86_64::*;
    let (spatial, yv, far) = (_mm512_set1_ps(spatial), _mm512_set1_ps(y), _mm512_set1_ps(f32::INFINITY));
    for (x, (l, c)) in row.iter_mut().zip(line.chunks_exact(3)).enumerate() {
        let nb = &cells[col_cells[x]];
        // SAFETY: each array of `nb` holds NEAR = 16 floats, one register's worth.
        let (cl, ca, cb, cx, cy) = unsafe {
            (
                _mm512_loadu_ps(nb.l.as_ptr()),
                _mm512_loadu_ps(nb.a.as_ptr()),
                _mm512_loadu_ps(nb.b.as_ptr()),
                _mm512_loadu_ps(nb.x.as_ptr()),
                _mm512_loadu_ps(nb.y.as_ptr()),
            )
        };
        let dl = _mm512_sub_ps(_mm512_set1_ps(c[0]), cl);
        let da = _mm512_sub_ps(_mm512_set1_ps(c[1]), ca);
        let db = _mm512_sub_ps(_mm512_set1_ps(c[2]), cb);
        let dx = _mm512_sub_ps(_mm512_set1_ps(x as f32), cx);
        let dy = _mm512_sub_ps(yv, cy);
        let colour = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dl, dl), _mm512_mul_ps(da, da)), _mm512_mul_ps(db, db));
        let place = _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy));
        let valid: __mmask16 = ((1u32 << nb.count) - 1) as __mmask16;
        let d = _mm512_mask_blend_ps(valid, far, _mm512_add_ps(colour, _mm512_mul_ps(spatial, place)));
        let hit = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d, far)
            & _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(d, _mm512_set1_ps(_mm512_reduce_min_ps(d)));
        // No lane below infinity: the scalar scan keeps centre 0.
        *l = if hit == 0 { 0 } else { nb.id[hit.trailing_zeros() as usize] };
    }
}

/// [`assign_row_avx512`] on AVX2: the first eight candidates' distances in one register, the
/// ninth (there are at most nine) by itself, in the same formula; the nearest is the first
/// lane holding the register's minimum unless the ninth is strictly nearer.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn assign_row_avx2(row: &mut [u32], line: &[f32], y: f32, col_cells: &[usize], cells: &[Near], spatial: f32) {
    use std::arch::x86_64::*;
    const _: () = assert!(NEAR >= 9, "a cell and its eight neighbours");
    let (spatial_v, yv, far) = (_mm256_set1_ps(spatial), _mm256_set1_ps(y), _mm256_set1_ps(f32::INFINITY));
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    for (x, (l, c)) in row.iter_mut().zip(line.chunks_exact(3)).enumerate() {
        let nb = &cells[col_cells[x]];
        let xf = x as f32;
        // SAFETY: each array of `nb` holds NEAR ≥ 8 floats.
        let (cl, ca, cb, cx, cy) = unsafe {
            (
                _mm256_loadu_ps(nb.l.as_ptr()),
                _mm256_loadu_ps(nb.a.as_ptr()),
                _mm256_loadu_ps(nb.b.as_ptr()),
                _mm256_loadu_ps(nb.x.as_ptr()),
                _mm256_loadu_ps(nb.y.as_ptr()),
            )
        };
        let dl = _mm256_sub_ps(_mm256_set1_ps(c[0]), cl);
        let da = _mm256_sub_ps(_mm256_set1_ps(c[1]), ca);
        let db = _mm256_sub_ps(_mm256_set1_ps(c[2]), cb);
        let (dx, dy) = (_mm256_sub_ps(_mm256_set1_ps(xf), cx), _mm256_sub_ps(yv, cy));
        let colour = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dl, dl), _mm256_mul_ps(da, da)), _mm256_mul_ps(db, db));
        let place = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
        let valid = _mm256_cmpgt_epi32(_mm256_set1_epi32(nb.count as i32), lane);
        let d =
            _mm256_blendv_ps(far, _mm256_add_ps(colour, _mm256_mul_ps(spatial_v, place)), _mm256_castsi256_ps(valid));
        let mut m = _mm256_min_ps(d, _mm256_permute2f128_ps::<1>(d, d));
        m = _mm256_min_ps(m, _mm256_shuffle_ps::<0b01_00_11_10>(m, m));
        m = _mm256_min_ps(m, _mm256_shuffle_ps::<0b10_11_00_01>(m, m));
        let nearest = _mm256_cvtss_f32(m);
        let ninth = (nb.count > 8).then(|| nb.distance(8, c, xf, y, spatial));
        *l = match ninth {
            Some(d8) if d8 < nearest => nb.id[8],
            // No lane below infinity: the scalar scan keeps centre 0.
            _ if nearest == f32::INFINITY => 0,
            _ => {
                let at_min = _mm256_cmp_ps::<_CMP_EQ_OQ>(d, m);
                nb.id[(_mm256_movemask_ps(at_min) as u32).trailing_zeros() as usize]
            }
        };
    }
}

/// The plain variant. Separate multiplies and adds (no fused multiply-add) in the order of the
/// intrinsics above, so every instruction set gives the same distances, bit for bit, and so
/// the same segments.
#[inline(always)]
fn assign_row_body(row: &mut [u32], line: &[f32], y: f32, col_cells: &[usize], cells: &[Near], spatial: f32) {
    for (x, (l, c)) in row.iter_mut().zip(line.chunks_exact(3)).enumerate() {
        let nb = &cells[col_cells[x]];
        let xf = x as f32;
        let d: [f32; NEAR] = std::array::from_fn(|q| nb.distance(q, c, xf, y, spatial));
        let mut best = (f32::INFINITY, 0u32);
        for (&dq, &id) in d[..nb.count].iter().zip(&nb.id) {
            if dq < best.0 {
                best = (dq, id);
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
        // ties, which must go to the first candidate in scan order on every path.
        let (gx, gy, width) = (5, 3, 40);
        let centres: Vec<[f32; 5]> = (0..gx * gy)
            .map(|k| [(k % 3) as f32 * 10.0, 0.0, (k % 2) as f32, (k % gx) as f32 * 8.0 + 4.0, 4.0])
            .collect();
        let cells: Vec<Near> = (0..gx)
            .map(|cx| {
                let mut nb = Near::default();
                nb.gather(&centres, gx, gy, cx, 1);
                nb
            })
            .collect();
        let line: Vec<f32> = (0..width).flat_map(|x| [(x % 3) as f32 * 10.0, 0.0, ((x / 3) % 2) as f32]).collect();
        let col_cells: Vec<usize> = (0..width).map(|x| x / 8).collect();
        let (mut fast, mut scalar) = (vec![0u32; width], vec![0u32; width]);
        for y in [0.0, 4.0, 6.5] {
            assign_row(&mut fast, &line, y, &col_cells, &cells, 0.3);
            assign_row_body(&mut scalar, &line, y, &col_cells, &cells, 0.3);
            assert_eq!(fast, scalar, "row at y = {y}");
        }
        assert!(scalar.iter().any(|&l| l != scalar[0]), "the rows take several centres");
    }

    #[test]
    fn tiny_and_empty_frames() {
        let (sp, _) = segment(&[10, 20, 30], 1, 1, &SlicParams::default());
        assert_eq!((sp.count, sp.label.clone()), (1, vec![0]));
        assert!(slic(&[], 0, 0, &SlicParams::default()).is_empty());
    }
}

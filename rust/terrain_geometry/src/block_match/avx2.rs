//! The matcher proper: one column of window sums at a time, 16 candidates a vector, a pixel's
//! candidate sums held in registers (the candidate count is a type parameter, so the loops over
//! it unroll).

use super::{BlockMatching, MatchRect};
use std::ops::Range;

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("popcnt")
            && std::is_x86_feature_detected!("bmi1")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Candidates a vector of 16-bit sums.
const LANES: usize = 16;
/// The most candidates this matcher takes (8 vectors; more are left to OpenCV).
pub const MAX_DISPARITIES: usize = 128;

pub struct Job<'a> {
    /// The prefiltered pair.
    pub left: &'a [u8],
    pub right: &'a [u8],
    pub width: usize,
    pub p: &'a BlockMatching,
    pub rect: MatchRect,
}

/// Where a window column's left pixel and right candidates start. OpenCV clamps both into the
/// image; inside the rectangle nothing is clamped.
#[derive(Clone, Copy)]
struct Cols {
    width: usize,
    ndisp: usize,
    max_d: isize,
}

impl Cols {
    fn left(&self, c: isize) -> usize {
        c.clamp(0, self.width as isize - 1) as usize
    }
    fn right(&self, c: isize) -> usize {
        (c - self.max_d).clamp(0, (self.width - self.ndisp) as isize) as usize
    }
}

impl Job<'_> {
    /// Matches image rows `rows` (within the rectangle) into `out`, their rows of the
    /// disparity image.
    pub fn rows(&self, rows: Range<usize>, out: &mut [i16]) {
        assert!(available() && out.len() == rows.len() * self.width);
        let half = (self.p.block_size / 2) as usize;
        assert!(rows.start >= half && (rows.end + half) * self.width <= self.left.len().min(self.right.len()));
        assert!(self.rect.x0 < self.rect.x1 && self.rect.x1 <= self.width);
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has the features (asserted). Rows are in the image (asserted above);
        // columns are clamped into it (`Cols`), and a row's candidate loads end at
        // `Cols::right(c) + ndisp ≤ width`.
        unsafe {
            match self.p.num_disparities as usize / LANES {
                1 => self.rows_avx2::<1>(rows, out),
                2 => self.rows_avx2::<2>(rows, out),
                3 => self.rows_avx2::<3>(rows, out),
                4 => self.rows_avx2::<4>(rows, out),
                5 => self.rows_avx2::<5>(rows, out),
                6 => self.rows_avx2::<6>(rows, out),
                7 => self.rows_avx2::<7>(rows, out),
                8 => self.rows_avx2::<8>(rows, out),
                n => panic!("{} disparities: at most {MAX_DISPARITIES}", n * LANES),
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt,bmi1")]
    unsafe fn rows_avx2<const C: usize>(&self, rows: Range<usize>, out: &mut [i16]) {
        let (p, w) = (self.p, self.width);
        let ndisp = C * LANES;
        let half = (p.block_size / 2) as usize;
        let block = p.block_size as usize;
        let cols = Cols { width: w, ndisp, max_d: (p.min_disparity + p.num_disparities - 1) as isize };
        // The window's rows: image rows [rows.start - half, rows.end + half).
        let first_row = rows.start - half;
        let n_rows = rows.len() + 2 * half;
        let (left, right) = (&self.left[first_row * w..], &self.right[first_row * w..]);
        // Per row: the window-column sums of |left − right| for each candidate, and of the
        // left texture |left − cap|.
        let mut hsad = vec![0u16; n_rows * ndisp];
        let mut htext = vec![0i32; n_rows];
        let h = hsad.as_mut_ptr();
        let load = |i: usize, k: usize| _mm256_loadu_si256(h.add(i * ndisp + k * LANES) as *const __m256i);
        macro_rules! update {
            ($i:expr, $add:expr, $sub:expr) => {{
                let i = $i;
                let row = i * w..(i + 1) * w;
                let (l, r) = (&left[row.clone()], &right[row]);
                update_row::<C>(h.add(i * ndisp), &mut htext[i], l, r, cols, p.prefilter_cap, $add, $sub)
            }};
        }
        for x in self.rect.x0..self.rect.x1 {
            let xi = x as isize;
            let (add, sub) = (xi + half as isize, xi - half as isize - 1);
            let first = x == self.rect.x0;
            if first {
                // The first column's sums from scratch: every column of its window but the last,
                // which the loops below add as they add each column's new one.
                for i in 0..n_rows {
                    for c in xi - half as isize..add {
                        update!(i, c, None);
                    }
                }
            }
            let sub = if first { None } else { Some(sub) };
            // The window of the stripe's first row: its `block` rows of column sums.
            let mut sums = [_mm256_setzero_si256(); C];
            let mut tsum = 0;
            for i in 0..block {
                update!(i, add, sub);
                for (k, s) in sums.iter_mut().enumerate() {
                    *s = _mm256_add_epi16(*s, load(i, k));
                }
                tsum += htext[i];
            }
            for y in rows.clone() {
                let j = y - rows.start;
                if j > 0 {
                    // Slide the window down a row: its new bottom row gets this column first.
                    let (new, old) = (j + block - 1, j - 1);
                    update!(new, add, sub);
                    for (k, s) in sums.iter_mut().enumerate() {
                        *s = _mm256_sub_epi16(_mm256_add_epi16(*s, load(new, k)), load(old, k));
                    }
                    tsum += htext[new] - htext[old];
                }
                out[j * w + x] = if tsum < p.texture_threshold { p.unmatched() } else { best::<C>(&sums, p) };
            }
        }
    }
}

/// |a − b| of unsigned bytes.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn absdiff(a: __m256i, b: __m256i) -> __m256i {
    _mm256_or_si256(_mm256_subs_epu8(a, b), _mm256_subs_epu8(b, a))
}

/// Adds window column `add` to one row's candidate sums `h` and its texture, and takes column
/// `sub` away (none for the first column's sums). Inlined into the AVX2 caller, as memchr does
/// (a `target_feature` function cannot be `inline(always)`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn update_row<const C: usize>(
    h: *mut u16,
    htext: &mut i32,
    lrow: &[u8],
    rrow: &[u8],
    cols: Cols,
    cap: i32,
    add: isize,
    sub: Option<isize>,
) {
    let (la, ra) = (lrow[cols.left(add)], cols.right(add));
    *htext += (la as i32 - cap).abs();
    let lv = _mm256_set1_epi8(la as i8);
    let rp = rrow.as_ptr().add(ra);
    // The last 16 candidates of an odd count: a 32-byte load would run past the row.
    let load16 = |p: *const u8| _mm256_castsi128_si256(_mm_loadu_si128(p as *const __m128i));
    let hp = |k: usize| h.add(k * LANES) as *mut __m256i;
    let add16 = |k: usize, v: __m128i| {
        _mm256_storeu_si256(hp(k), _mm256_add_epi16(_mm256_loadu_si256(hp(k)), _mm256_cvtepi8_epi16(v)))
    };
    match sub {
        None => {
            // Differences are 0..=62 (twice the cap, at most 31 here): as signed bytes they are
            // the same numbers.
            for k in (0..C / 2 * 2).step_by(2) {
                let d = absdiff(lv, _mm256_loadu_si256(rp.add(k * LANES) as *const __m256i));
                add16(k, _mm256_castsi256_si128(d));
                add16(k + 1, _mm256_extracti128_si256(d, 1));
            }
            if C % 2 == 1 {
                let d = absdiff(lv, load16(rp.add((C - 1) * LANES)));
                add16(C - 1, _mm256_castsi256_si128(d));
            }
        }
        Some(sub) => {
            let (ls, rs) = (lrow[cols.left(sub)], cols.right(sub));
            *htext -= (ls as i32 - cap).abs();
            let lsv = _mm256_set1_epi8(ls as i8);
            let sp = rrow.as_ptr().add(rs);
            // The change of each sum, new difference less old, fits a signed byte (−62..=62).
            for k in (0..C / 2 * 2).step_by(2) {
                let dn = absdiff(lv, _mm256_loadu_si256(rp.add(k * LANES) as *const __m256i));
                let ds = absdiff(lsv, _mm256_loadu_si256(sp.add(k * LANES) as *const __m256i));
                let delta = _mm256_sub_epi8(dn, ds);
                add16(k, _mm256_castsi256_si128(delta));
                add16(k + 1, _mm256_extracti128_si256(delta, 1));
            }
            if C % 2 == 1 {
                let dn = absdiff(lv, load16(rp.add((C - 1) * LANES)));
                let ds = absdiff(lsv, load16(sp.add((C - 1) * LANES)));
                add16(C - 1, _mm256_castsi256_si128(_mm256_sub_epi8(dn, ds)));
            }
        }
    }
}

/// The disparity of one pixel from its candidates' window sums, as OpenCV decides it.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn best<const C: usize>(sums: &[__m256i; C], p: &BlockMatching) -> i16 {
    let ndisp = C * LANES;
    let mut m = sums[0];
    for s in &sums[1..] {
        m = _mm256_min_epu16(m, *s);
    }
    let m = _mm_min_epu16(_mm256_castsi256_si128(m), _mm256_extracti128_si256(m, 1));
    let min_sad = _mm_extract_epi16(_mm_minpos_epu16(m), 0) as u16;
    // The first candidate that reaches it (OpenCV keeps the first of equal sums).
    let vmin = _mm256_set1_epi16(min_sad as i16);
    let mut mind = ndisp;
    for k in (0..C).rev() {
        let hit = _mm256_movemask_epi8(_mm256_cmpeq_epi16(sums[k], vmin)) as u32;
        mind = if hit != 0 { k * LANES + hit.trailing_zeros() as usize / 2 } else { mind };
    }
    // The sums as numbers, for the neighbours' tests: only the first `ndisp` are written and read.
    let mut sad = std::mem::MaybeUninit::<[u16; MAX_DISPARITIES]>::uninit();
    let sp = sad.as_mut_ptr() as *mut u16;
    for (k, s) in sums.iter().enumerate() {
        _mm256_storeu_si256(sp.add(k * LANES) as *mut __m256i, *s);
    }
    let sad = |d: usize| {
        debug_assert!(d < ndisp);
        *sp.add(d) as i32
    };
    if p.uniqueness_ratio > 0 {
        // No candidate more than one step from the best may cost ≤ min · (1 + ratio): count
        // all that do, less the best and its neighbours.
        let min = min_sad as i32;
        let thresh = (min + min * p.uniqueness_ratio / 100).min(u16::MAX as i32);
        let vt = _mm256_set1_epi16(thresh as u16 as i16);
        let mut close = _mm256_setzero_si256();
        for s in sums {
            close = _mm256_sub_epi16(close, _mm256_cmpeq_epi16(_mm256_min_epu16(*s, vt), *s));
        }
        // A lane counts at most 8 a half, 16 once the halves are added: each fits its low byte,
        // so the bytes' sum is the lanes' sum.
        let c = _mm_add_epi16(_mm256_castsi256_si128(close), _mm256_extracti128_si256(close, 1));
        let c = _mm_sad_epu8(c, _mm_setzero_si128());
        let close = (_mm_cvtsi128_si64(c) + _mm_extract_epi64(c, 1)) as usize;
        let near = (mind.saturating_sub(1)..=(mind + 1).min(ndisp - 1)).filter(|&d| sad(d) <= thresh).count();
        if close > near {
            return p.unmatched();
        }
    }
    let d = p.num_disparities - mind as i32 - 1 + p.min_disparity;
    let fraction = if 0 < mind && mind < ndisp - 1 {
        let (next, prev) = (sad(mind + 1), sad(mind - 1));
        let den = next + prev - 2 * sad(mind) + (next - prev).abs();
        if den != 0 {
            (next - prev) * 256 / den
        } else {
            0
        }
    } else {
        0
    };
    ((d * 256 + fraction + 15) >> 4) as i16
}

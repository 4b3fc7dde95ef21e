//! An MBConv block (1×1 expand, depthwise, 1×1 project, skip) run as one pass over bands of
//! rows: the expanded map, six times the block's input, never exists whole. Each thread walks
//! its share of output rows keeping only the expanded rows its next depthwise rows read, so
//! expand, depthwise and project work on data in cache and each expanded row is made once
//! (bar one kernel's height at each thread's first rows). Every value is the same to the bit
//! as running the three layers one after another over whole maps (the same kernels, the same
//! sums in the same order). A block without expansion can take the network's stem in the
//! expansion's place ([`Block::forward_after`]), its rows made as they are read.

use crate::efficientnet::Block;
use crate::ops::{depthwise_row, same_padding, Activation, Conv, Epilogue, Map, MapView, BAND_BYTES};
use rayon::prelude::*;

impl Block {
    /// The block's output for input `x` (ReLU6 after expand and depthwise, the skip added
    /// after the projection).
    pub fn forward(&self, x: &Map) -> Map {
        if let Some(e) = &self.expand {
            assert!(e.k == 1 && e.stride == 1 && e.cin == x.c, "an expansion is a 1x1 convolution of the input");
        }
        self.run(Feed { conv: self.expand.as_ref(), x })
    }

    /// The block's output for input ReLU6(`stem`(`image`)), the stem's rows made band by band
    /// as the depthwise reads them, as an expansion's are: the stem's output (9.8 MB for a
    /// 640×480 image) never exists whole. For a block without expansion or skip (EfficientNet's
    /// first).
    pub fn forward_after(&self, stem: &Conv, image: &Map) -> Map {
        assert!(self.expand.is_none() && !self.skip, "a stem feeds a block without expansion or skip");
        assert_eq!(stem.cin, image.c, "stem input channels");
        self.run(Feed { conv: Some(stem), x: image })
    }

    fn run(&self, feed: Feed) -> Map {
        let dw = &self.depthwise;
        let (k, s, ce) = (dw.k, dw.stride, dw.c);
        // The depthwise's input: the feed's rows.
        let (ih, iw, ic) = feed.size();
        let (oh, pt) = same_padding(ih, k, s);
        let (ow, pl) = same_padding(iw, k, s);
        let cout = self.project.cout;
        assert_eq!(ic, ce, "block channels");
        assert!(self.project.k == 1 && self.project.stride == 1 && self.project.cin == ce, "a 1x1 projection");
        let x = feed.x;
        if self.skip {
            assert!((oh, ow, cout) == (x.h, x.w, x.c), "a skip keeps the shape");
        }
        // Every value is written by a step's projection.
        let mut out = Map::for_overwrite(oh, ow, cout);
        if out.data.is_empty() {
            return out;
        }
        // Output rows per step: what one step's expanded input rows and depthwise rows take
        // stays within a band of cache.
        let step = (BAND_BYTES / (4 * ce * (iw * s + ow))).max(1);
        // Two shares a thread, so an uneven share does not leave a core idle for long.
        let share = oh.div_ceil(rayon::current_num_threads() * 2).max(step);
        let out_row = ow * cout;
        out.data.par_chunks_mut(share * out_row).enumerate().for_each(|(i, o)| {
            let first = i * share;
            let mut scratch = Scratch::take();
            let mut expanded = Expanded::new(std::mem::take(&mut scratch.expanded));
            scratch.depthwise.resize(scratch.depthwise.len().max(step * ow * ce), 0.0);
            let (depthwise, patches) = (&mut scratch.depthwise, &mut scratch.patches);
            for (j, o) in o.chunks_mut(step * out_row).enumerate() {
                let (a, n) = (first + j * step, o.len() / out_row);
                // Input rows the depthwise rows a..a+n read.
                let lo = (a * s).saturating_sub(pt);
                let hi = ((a + n - 1) * s + k - pt).min(ih);
                let input = match feed.conv {
                    Some(conv) => expanded.rows(conv, x, (iw, ce), lo, hi, patches),
                    None => x.rows(lo, hi),
                };
                let d = &mut depthwise[..n * ow * ce];
                for (r, row) in d.chunks_mut(ow * ce).enumerate() {
                    // `input` starts at row lo; row a's window starts at a·s − pt.
                    depthwise_row(dw, input, r, (pt + lo - a * s, pl), Activation::Relu6, row);
                }
                let residual = self.skip.then(|| &x.data[a * out_row..(a + n) * out_row]);
                self.project.pointwise_into(d, Epilogue { act: Activation::None, residual }, o);
            }
            scratch.expanded = expanded.rows;
            scratch.give_back();
        });
        out
    }
}

/// What a block's depthwise reads: `x` itself, or ReLU6(`conv`(`x`)) made as it is read (the
/// block's 1×1 expansion of its input, or the network's stem over the image).
#[derive(Clone, Copy)]
struct Feed<'a> {
    conv: Option<&'a Conv>,
    x: &'a Map,
}

impl Feed<'_> {
    /// Height, width and channels of the map the depthwise reads.
    fn size(&self) -> (usize, usize, usize) {
        match self.conv {
            Some(conv) => {
                let (h, w) = conv.output_size(self.x);
                (h, w, conv.cout)
            }
            None => (self.x.h, self.x.w, self.x.c),
        }
    }
}

/// Expanded input rows `lo..hi`, kept between steps in one buffer, made once a share. New rows
/// are written after the kept ones; the kept rows move to the buffer's front only when it would
/// outgrow [`KEEP_BYTES`], not every step (a 3x3 kernel keeps two of every three rows it reads,
/// and moving them each step copied twice the expanded map).
struct Expanded {
    /// Row `base` sits at the front of `rows`; rows up to `hi` are made.
    base: usize,
    hi: usize,
    rows: Vec<f32>,
}

/// A thread's buffers for a share's expanded and depthwise rows, kept from one share (and
/// block, and frame) to the next. Made afresh each share they were zeroed, grown step by step
/// (each growth a copy) and freed: ~3 % of the backbone's time went to memset and realloc.
/// Every value a share reads it has written first, so what a buffer held before does not matter.
#[derive(Default)]
struct Scratch {
    expanded: Vec<f32>,
    depthwise: Vec<f32>,
    /// A stem's im2col patches.
    patches: Vec<f32>,
}

thread_local! {
    static SCRATCH: std::cell::Cell<Scratch> = std::cell::Cell::new(Scratch::default());
}

impl Scratch {
    /// This thread's buffers (empty ones if a share on this thread holds them already, as when
    /// rayon runs another share while this one waits).
    fn take() -> Scratch {
        SCRATCH.take()
    }

    fn give_back(self) {
        SCRATCH.set(self)
    }
}

/// How far the buffer of expanded rows may grow before its kept rows move to the front [bytes]:
/// a few steps' rows, so what a step touches still fits the core's cache.
const KEEP_BYTES: usize = 2 * BAND_BYTES;

impl Expanded {
    /// Starts with no rows made, in `rows` (whatever it holds is overwritten before it is read).
    fn new(rows: Vec<f32>) -> Expanded {
        Expanded { base: 0, hi: 0, rows }
    }

    /// Rows `lo..hi` of ReLU6(conv(x)), `w` pixels of `c` channels each: those already made are
    /// kept, those above `lo` dropped, the rest made now (`patches` a stem's scratch). `lo` and
    /// `hi` never go back.
    fn rows<'a>(
        &'a mut self,
        conv: &Conv,
        x: &Map,
        (w, c): (usize, usize),
        lo: usize,
        hi: usize,
        patches: &mut Vec<f32>,
    ) -> MapView<'a> {
        let row_out = w * c;
        let start = if lo >= self.hi {
            self.base = lo;
            lo
        } else {
            if (hi - self.base) * row_out * 4 > KEEP_BYTES.max(2 * (hi - lo) * row_out * 4) {
                self.rows.copy_within((lo - self.base) * row_out..(self.hi - self.base) * row_out, 0);
                self.base = lo;
            }
            self.hi
        };
        if self.rows.len() < (hi - self.base) * row_out {
            self.rows.resize((hi - self.base) * row_out, 0.0);
        }
        let relu6 = Epilogue { act: Activation::Relu6, residual: None };
        let made = &mut self.rows[(start - self.base) * row_out..(hi - self.base) * row_out];
        conv.rows_into(x, start, relu6, made, patches);
        self.hi = hi;
        MapView { h: hi - lo, w, c, data: &self.rows[(lo - self.base) * row_out..(hi - self.base) * row_out] }
    }
}

#[cfg(test)]
mod tests {
    use crate::efficientnet::Block;
    use crate::ops::{Activation, BatchNorm, Conv, Depthwise, Epilogue, Map};

    fn wave(n: usize, f: f32) -> Vec<f32> {
        (0..n).map(|i| (i as f32 * f).sin()).collect()
    }

    fn block(cin: usize, ce: usize, cout: usize, k: usize, stride: usize, expand: bool, skip: bool) -> Block {
        let bn =
            |c: usize| BatchNorm { scale: wave(c, 0.3).iter().map(|v| 1.0 + 0.2 * v).collect(), shift: wave(c, 0.7) };
        Block {
            expand: expand.then(|| Conv::from_torch(&wave(ce * cin, 0.13), &[ce, cin, 1, 1], 1, Some(&bn(ce)))),
            depthwise: Depthwise::from_torch(&wave(ce * k * k, 0.29), &[ce, 1, k, k], stride, &bn(ce)),
            project: Conv::from_torch(&wave(cout * ce, 0.17), &[cout, ce, 1, 1], 1, Some(&bn(cout))),
            skip,
        }
    }

    /// The three layers over whole maps, one after another.
    fn layer_by_layer(b: &Block, x: &Map) -> Map {
        let relu6 = Epilogue { act: Activation::Relu6, residual: None };
        let e = b.expand.as_ref().map_or_else(|| x.clone(), |e| e.forward_fused(x, relu6));
        let d = b.depthwise.forward_fused(&e, Activation::Relu6);
        b.project.forward_fused(&d, Epilogue { act: Activation::None, residual: b.skip.then_some(&x.data[..]) })
    }

    #[test]
    fn the_banded_block_equals_its_layers_to_the_bit() {
        // Strides 1 and 2, kernels 3 and 5, odd sizes, with and without expansion and skip;
        // wide enough maps that a step is one row, and on one, two and three threads (shares
        // that start mid-way through the image, and shares long enough that the kept rows move
        // to the front of their buffer).
        for (h, w, cin, ce, cout, k, s, expand, skip) in [
            (17, 23, 8, 48, 8, 3, 1, true, true),
            (17, 23, 8, 48, 12, 5, 2, true, false),
            (9, 6, 16, 16, 8, 3, 1, false, false),
            (40, 700, 4, 24, 4, 5, 1, true, true),
            (33, 900, 4, 96, 6, 3, 2, true, false),
            (2, 3, 4, 8, 4, 5, 2, true, false),
        ] {
            let x = Map { h, w, c: cin, data: wave(h * w * cin, 0.011).iter().map(|v| 3.0 * v).collect() };
            let b = block(cin, ce, cout, k, s, expand, skip);
            let want = layer_by_layer(&b, &x);
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let got = pool.install(|| b.forward(&x));
                assert_eq!((got.h, got.w, got.c), (want.h, want.w, want.c));
                let same = got.data.iter().zip(&want.data).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{h}x{w} k{k} s{s} expand {expand} skip {skip}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_block_fed_by_the_stem_equals_the_stem_then_the_block_to_the_bit() {
        // EfficientNet's first block (no expansion, no skip) after a 3x3 stride-2 stem, with
        // images of odd sizes (SAME padding uneven), on one, two and three threads; the stem's
        // rows made band by band inside the block must be the rows the whole stem makes. Images
        // 4100 wide make a step one row, so rows are kept from step to step and moved to the
        // front of their buffer.
        for (h, w, k, s) in [(37, 53, 3, 1), (30, 4100, 3, 1), (31, 4100, 5, 2), (9, 14, 5, 2), (3, 5, 3, 1)] {
            let image = Map { h, w, c: 3, data: wave(h * w * 3, 0.017).iter().map(|v| 2.0 * v).collect() };
            let bn = |c: usize| BatchNorm {
                scale: wave(c, 0.3).iter().map(|v| 1.0 + 0.2 * v).collect(),
                shift: wave(c, 0.7),
            };
            let stem = Conv::from_torch(&wave(16 * 3 * 9, 0.19), &[16, 3, 3, 3], 2, Some(&bn(16)));
            let b = block(16, 16, 8, k, s, false, false);
            let relu6 = Epilogue { act: Activation::Relu6, residual: None };
            let want = layer_by_layer(&b, &stem.forward_fused(&image, relu6));
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let got = pool.install(|| b.forward_after(&stem, &image));
                assert_eq!((got.h, got.w, got.c), (want.h, want.w, want.c));
                let same = got.data.iter().zip(&want.data).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{h}x{w} k{k} s{s}, {threads} threads");
            }
        }
    }
}

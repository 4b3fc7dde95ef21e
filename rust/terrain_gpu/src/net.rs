//! The shipped backbones' layers on the GPU: weights uploaded once, and for each frame size a
//! recorded list of dispatches (every intermediate map its own buffer, allocated once per size).

use crate::context::{Gpu, GpuError, Kernel, Step};
use terrain_features::backbone::{Backbone, EfficientNetFeatures, BASE_TAP, TAPS};
use terrain_features::efficientnet;
use terrain_features::ops::{same_padding, Conv, Depthwise};
use terrain_features::paper::PaperFeatures;

/// Activation codes the kernels take.
const NONE: u32 = 0;
const RELU: u32 = 1;
const RELU6: u32 = 2;

struct ConvW {
    k: usize,
    stride: usize,
    cin: usize,
    cout: usize,
    same: bool,
    weight: wgpu::Buffer,
    bias: wgpu::Buffer,
}

impl ConvW {
    fn upload(gpu: &Gpu, c: &Conv) -> ConvW {
        ConvW {
            k: c.k,
            stride: c.stride,
            cin: c.cin,
            cout: c.cout,
            same: c.same,
            weight: gpu.floats("conv weight", &c.weight),
            bias: gpu.floats("conv bias", &c.bias),
        }
    }
}

struct DepthwiseW {
    k: usize,
    stride: usize,
    c: usize,
    weight: wgpu::Buffer,
    bias: wgpu::Buffer,
}

struct BlockW {
    expand: Option<ConvW>,
    depthwise: DepthwiseW,
    project: ConvW,
    skip: bool,
}

enum Layers {
    EfficientNet { stem: ConvW, blocks: Vec<BlockW> },
    Paper { conv1: ConvW, conv2: ConvW },
}

/// A backbone's weights on the device.
pub struct GpuNet {
    layers: Layers,
    /// Input scaling: (v − sub) · mul per channel.
    sub: [f32; 3],
    mul: [f32; 3],
}

/// A map on the device, height × width × channels, channels innermost.
pub(crate) struct Tensor {
    pub h: usize,
    pub w: usize,
    pub c: usize,
    pub buf: wgpu::Buffer,
}

impl Tensor {
    fn new(gpu: &Gpu, h: usize, w: usize, c: usize) -> Tensor {
        Tensor { h, w, c, buf: gpu.storage("map", (h * w * c * 4) as u64) }
    }
    pub fn len(&self) -> usize {
        self.h * self.w * self.c
    }
}

/// A frame size's dispatches, from the frame's bytes to the feature grid.
pub(crate) struct NetPlan {
    pub frame: wgpu::Buffer,
    pub steps: Vec<Step>,
    pub features: Tensor,
    /// Grid geometry as the CPU path's FeatureGrid: stride [px] and cell 0's centre [px].
    pub stride: usize,
    pub offset: f32,
}

impl GpuNet {
    /// The same layers as `backbone`'s CPU path; an unknown backbone type is unsupported.
    pub fn upload(gpu: &Gpu, backbone: &dyn Backbone) -> Result<GpuNet, GpuError> {
        let any = backbone.as_any();
        if let Some(e) = any.downcast_ref::<EfficientNetFeatures>() {
            let net = e.net();
            let blocks = (0..net.blocks())
                .map(|i| {
                    let b = net.block(i);
                    let d: &Depthwise = &b.depthwise;
                    BlockW {
                        expand: b.expand.as_ref().map(|c| ConvW::upload(gpu, c)),
                        depthwise: DepthwiseW {
                            k: d.k,
                            stride: d.stride,
                            c: d.c,
                            weight: gpu.floats("dw weight", &d.weight),
                            bias: gpu.floats("dw bias", &d.bias),
                        },
                        project: ConvW::upload(gpu, &b.project),
                        skip: b.skip,
                    }
                })
                .collect();
            let layers = Layers::EfficientNet { stem: ConvW::upload(gpu, net.stem()), blocks };
            use terrain_features::efficientnet::{INPUT_MEAN, INPUT_SCALE};
            return Ok(GpuNet { layers, sub: [INPUT_MEAN; 3], mul: [INPUT_SCALE; 3] });
        }
        if let Some(p) = any.downcast_ref::<PaperFeatures>() {
            let [c1, c2] = p.net().convs();
            return Ok(GpuNet {
                layers: Layers::Paper { conv1: ConvW::upload(gpu, c1), conv2: ConvW::upload(gpu, c2) },
                sub: p.net().mean_rgb(),
                mul: [1.0; 3],
            });
        }
        Err(GpuError::Unsupported(format!("backbone {:?} has no GPU layers", backbone.name())))
    }

    pub(crate) fn plan(&self, gpu: &Gpu, width: usize, height: usize) -> NetPlan {
        let frame = gpu.storage("frame", (width * height * 3) as u64);
        let mut steps = Vec::new();
        let x = Tensor::new(gpu, height, width, 3);
        let (s, m) = (self.sub, self.mul);
        let f = |v: f32| v.to_bits();
        let params = [x.len() as u32, 0, 0, 0, f(s[0]), f(s[1]), f(s[2]), 0, f(m[0]), f(m[1]), f(m[2]), 0];
        steps.push(gpu.step(Kernel::Input, &params, &[&frame, &x.buf], x.len() as u64));
        let (features, stride, offset) = match &self.layers {
            Layers::EfficientNet { stem, blocks } => {
                // Every map kept (an arena indexed by position): a block's skip reads its input,
                // and the hypercolumn reads four taps.
                let mut maps = vec![conv(gpu, &mut steps, &x, stem, RELU6, None)];
                let mut taps = Vec::new();
                for (i, b) in blocks.iter().enumerate().take(TAPS[TAPS.len() - 1] + 1) {
                    let input = maps.len() - 1;
                    if let Some(e) = &b.expand {
                        let t = conv(gpu, &mut steps, &maps[input], e, RELU6, None);
                        maps.push(t);
                    }
                    let t = depthwise(gpu, &mut steps, &maps[maps.len() - 1], &b.depthwise);
                    maps.push(t);
                    let t =
                        conv(gpu, &mut steps, &maps[maps.len() - 1], &b.project, NONE, b.skip.then(|| &maps[input]));
                    maps.push(t);
                    if TAPS.contains(&i) {
                        taps.push(maps.len() - 1);
                    }
                }
                let stride = efficientnet::geometry_after(BASE_TAP).0;
                let out = hypercolumn(
                    gpu,
                    &mut steps,
                    &TAPS.iter().zip(&taps).map(|(&t, &m)| (t, &maps[m])).collect::<Vec<_>>(),
                );
                (out, stride, (stride as f32 - 1.0) / 2.0)
            }
            Layers::Paper { conv1, conv2 } => {
                let y = conv(gpu, &mut steps, &x, conv1, RELU, None);
                let y = maxpool2(gpu, &mut steps, &y);
                let y = conv(gpu, &mut steps, &y, conv2, RELU, None);
                (maxpool2(gpu, &mut steps, &y), 16, 29.0)
            }
        };
        NetPlan { frame, steps, features, stride, offset }
    }
}

/// `x` through `c`, then the activation, then (an MBConv skip) plus `residual`.
fn conv(gpu: &Gpu, steps: &mut Vec<Step>, x: &Tensor, c: &ConvW, act: u32, residual: Option<&Tensor>) -> Tensor {
    assert_eq!(x.c, c.cin, "conv input channels");
    if c.k == 1 && c.stride == 1 {
        let y = Tensor::new(gpu, x.h, x.w, c.cout);
        let rows = (x.h * x.w) as u32;
        let params = [rows, c.cin as u32, c.cout as u32, act, residual.is_some() as u32];
        // Without a skip the residual binding is any buffer: the kernel never reads it.
        let res = residual.map_or(&x.buf, |r| &r.buf);
        let blocks = (c.cout as u64).div_ceil(4) * (rows as u64).div_ceil(4);
        steps.push(gpu.step(Kernel::Pointwise, &params, &[&x.buf, &c.weight, &c.bias, res, &y.buf], blocks));
        return y;
    }
    assert!(residual.is_none(), "skips only follow 1x1 projections");
    let valid = |i: usize| if i >= c.k { ((i - c.k) / c.stride + 1, 0) } else { (0, 0) };
    let ((oh, pt), (ow, pl)) = if c.same {
        (same_padding(x.h, c.k, c.stride), same_padding(x.w, c.k, c.stride))
    } else {
        (valid(x.h), valid(x.w))
    };
    let y = Tensor::new(gpu, oh, ow, c.cout);
    let params = [x.h, x.w, c.cin, oh, ow, c.cout, c.k, c.stride, pt, pl, act as usize].map(|v| v as u32);
    steps.push(gpu.step(
        Kernel::Conv,
        &params,
        &[&x.buf, &c.weight, &c.bias, &y.buf],
        (oh * ow * c.cout.div_ceil(4)) as u64,
    ));
    y
}

/// Depthwise, SAME padding, ReLU6 (MBConv's).
fn depthwise(gpu: &Gpu, steps: &mut Vec<Step>, x: &Tensor, d: &DepthwiseW) -> Tensor {
    assert_eq!(x.c, d.c, "depthwise channels");
    let (oh, pt) = same_padding(x.h, d.k, d.stride);
    let (ow, pl) = same_padding(x.w, d.k, d.stride);
    let y = Tensor::new(gpu, oh, ow, d.c);
    let params = [x.h, x.w, d.c, oh, ow, d.k, d.stride, pt, pl, RELU6 as usize].map(|v| v as u32);
    steps.push(gpu.step(
        Kernel::Depthwise,
        &params,
        &[&x.buf, &d.weight, &d.bias, &y.buf],
        (oh * ow * d.c.div_ceil(4)) as u64,
    ));
    y
}

fn maxpool2(gpu: &Gpu, steps: &mut Vec<Step>, x: &Tensor) -> Tensor {
    let y = Tensor::new(gpu, x.h / 2, x.w / 2, x.c);
    let params = [x.w, x.c, y.h, y.w].map(|v| v as u32);
    steps.push(gpu.step(Kernel::MaxPool2, &params, &[&x.buf, &y.buf], y.len() as u64));
    y
}

/// The hypercolumn of `taps` ((block, map), ascending) on the grid of [`BASE_TAP`]'s map:
/// finer taps averaged into its cells, coarser ones upsampled, channel blocks in tap order.
fn hypercolumn(gpu: &Gpu, steps: &mut Vec<Step>, taps: &[(usize, &Tensor)]) -> Tensor {
    let base = taps.iter().find(|(t, _)| *t == BASE_TAP).expect("the base tap is tapped").1;
    let total: usize = taps.iter().map(|(_, m)| m.c).sum();
    let out = Tensor::new(gpu, base.h, base.w, total);
    let stride = |t: usize| efficientnet::geometry_after(t).0;
    let mut off = 0;
    for &(t, m) in taps {
        let kernel = match t.cmp(&BASE_TAP) {
            std::cmp::Ordering::Less => Kernel::PoolInto,
            std::cmp::Ordering::Equal => Kernel::CopyInto,
            std::cmp::Ordering::Greater => Kernel::UpsampleInto,
        };
        let f = m.h.div_ceil(base.h).max(1);
        let params = [base.h, base.w, total, off, m.h, m.w, m.c, f, stride(BASE_TAP), stride(t)].map(|v| v as u32);
        steps.push(gpu.step(kernel, &params, &[&m.buf, &out.buf], (base.h * base.w * m.c) as u64));
        off += m.c;
    }
    out
}

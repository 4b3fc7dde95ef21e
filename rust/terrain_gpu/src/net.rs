//! A backbone's layers on the GPU, from the graph it describes (`terrain_features::net_graph`):
//! weights uploaded once, and for each frame size a recorded list of dispatches (every
//! intermediate map its own buffer, allocated once per size).

use crate::context::{Gpu, GpuError, Kernel, Step};
use terrain_features::backbone::Backbone;
use terrain_features::net_graph::{Activation, Op};
use terrain_features::ops::{same_padding, Conv};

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

/// One step of the backbone's [`NetGraph`] with its weights on the device.
enum OpW {
    Conv { input: usize, w: ConvW, act: u32, skip: Option<usize> },
    Depthwise { input: usize, w: DepthwiseW, act: u32 },
    MaxPool2 { input: usize },
    Hypercolumn { taps: Vec<(usize, usize)>, base_stride: usize },
}

fn act_code(a: Activation) -> u32 {
    match a {
        Activation::None => NONE,
        Activation::Relu => RELU,
        Activation::Relu6 => RELU6,
    }
}

/// A backbone's weights on the device.
pub struct GpuNet {
    ops: Vec<OpW>,
    /// Input scaling: (v − sub) · mul per channel.
    sub: [f32; 3],
    mul: [f32; 3],
    /// The last map's grid: stride [px], cell 0's centre [px].
    stride: usize,
    offset: f32,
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
    /// The layers `backbone` describes ([`Backbone::graph`]), as its CPU path runs them; a
    /// backbone without a description is unsupported.
    pub fn upload(gpu: &Gpu, backbone: &dyn Backbone) -> Result<GpuNet, GpuError> {
        let unsupported = |why: String| GpuError::Unsupported(format!("backbone {:?} {why}", backbone.name()));
        let graph = backbone.graph().ok_or_else(|| unsupported("has no GPU layers".into()))?;
        graph.check().map_err(|e| unsupported(format!("describes a broken graph: {e}")))?;
        let ops = graph
            .ops
            .iter()
            .map(|op| match op {
                Op::Conv { input, conv, act, skip } => {
                    OpW::Conv { input: *input, w: ConvW::upload(gpu, conv), act: act_code(*act), skip: *skip }
                }
                Op::Depthwise { input, conv, act } => OpW::Depthwise {
                    input: *input,
                    w: DepthwiseW {
                        k: conv.k,
                        stride: conv.stride,
                        c: conv.c,
                        weight: gpu.floats("dw weight", &conv.weight),
                        bias: gpu.floats("dw bias", &conv.bias),
                    },
                    act: act_code(*act),
                },
                Op::MaxPool2 { input } => OpW::MaxPool2 { input: *input },
                Op::Hypercolumn { taps, base_stride } => {
                    OpW::Hypercolumn { taps: taps.clone(), base_stride: *base_stride }
                }
            })
            .collect();
        Ok(GpuNet { ops, sub: graph.input_sub, mul: graph.input_mul, stride: graph.stride, offset: graph.offset })
    }

    pub(crate) fn plan(&self, gpu: &Gpu, width: usize, height: usize) -> NetPlan {
        let frame = gpu.storage("frame", (width * height * 3) as u64);
        let mut steps = Vec::new();
        let x = Tensor::new(gpu, height, width, 3);
        let (s, m) = (self.sub, self.mul);
        let f = |v: f32| v.to_bits();
        let params = [x.len() as u32, 0, 0, 0, f(s[0]), f(s[1]), f(s[2]), 0, f(m[0]), f(m[1]), f(m[2]), 0];
        steps.push(gpu.step(Kernel::Input, &params, &[&frame, &x.buf], x.len() as u64));
        // Every map kept (an arena indexed as the graph's): skips and taps read earlier maps.
        let mut maps = vec![x];
        for op in &self.ops {
            let y = match op {
                OpW::Conv { input, w, act, skip } => {
                    conv(gpu, &mut steps, &maps[*input], w, *act, skip.map(|k| &maps[k]))
                }
                OpW::Depthwise { input, w, act } => depthwise(gpu, &mut steps, &maps[*input], w, *act),
                OpW::MaxPool2 { input } => maxpool2(gpu, &mut steps, &maps[*input]),
                OpW::Hypercolumn { taps, base_stride } => hypercolumn(
                    gpu,
                    &mut steps,
                    &taps.iter().map(|&(k, s)| (s, &maps[k])).collect::<Vec<_>>(),
                    *base_stride,
                ),
            };
            maps.push(y);
        }
        let features = maps.pop().expect("the input map at least");
        NetPlan { frame, steps, features, stride: self.stride, offset: self.offset }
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

/// Depthwise, SAME padding, then the activation.
fn depthwise(gpu: &Gpu, steps: &mut Vec<Step>, x: &Tensor, d: &DepthwiseW, act: u32) -> Tensor {
    assert_eq!(x.c, d.c, "depthwise channels");
    let (oh, pt) = same_padding(x.h, d.k, d.stride);
    let (ow, pl) = same_padding(x.w, d.k, d.stride);
    let y = Tensor::new(gpu, oh, ow, d.c);
    let params = [x.h, x.w, d.c, oh, ow, d.k, d.stride, pt, pl, act as usize].map(|v| v as u32);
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

/// The hypercolumn of `taps` ((stride [px], map), channel blocks in this order) on the grid of
/// the tap with stride `base_stride`: finer taps averaged into its cells, coarser ones
/// upsampled.
fn hypercolumn(gpu: &Gpu, steps: &mut Vec<Step>, taps: &[(usize, &Tensor)], base_stride: usize) -> Tensor {
    let base = taps.iter().find(|(s, _)| *s == base_stride).expect("checked: a tap has the base stride").1;
    let total: usize = taps.iter().map(|(_, m)| m.c).sum();
    let out = Tensor::new(gpu, base.h, base.w, total);
    let mut off = 0;
    for &(s, m) in taps {
        let kernel = match s.cmp(&base_stride) {
            std::cmp::Ordering::Less => Kernel::PoolInto,
            std::cmp::Ordering::Equal => Kernel::CopyInto,
            std::cmp::Ordering::Greater => Kernel::UpsampleInto,
        };
        let f = m.h.div_ceil(base.h).max(1);
        let params = [base.h, base.w, total, off, m.h, m.w, m.c, f, base_stride, s].map(|v| v as u32);
        steps.push(gpu.step(kernel, &params, &[&m.buf, &out.buf], (base.h * base.w * m.c) as u64));
        off += m.c;
    }
    out
}

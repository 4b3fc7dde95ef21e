// Direct convolution on channels-last maps, weights [ky][kx][cin][cout], one invocation per
// output value; padding given explicitly (TensorFlow SAME or none). Activation: 0 none,
// 1 ReLU, 2 ReLU6. Used where im2col would be wasteful on a GPU: the stems (3 input channels)
// and the paper's conv2.
struct Params {
    ih: u32, iw: u32, cin: u32, oh: u32,
    ow: u32, cout: u32, k: u32, stride: u32,
    pad_top: u32, pad_left: u32, act: u32, _a: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> weight: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;

fn activate(x: f32, act: u32) -> f32 {
    if (act == 1u) { return max(x, 0.0); }
    if (act == 2u) { return clamp(x, 0.0, 6.0); }
    return x;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= p.oh * p.ow * p.cout) { return; }
    let co = i % p.cout;
    let pix = i / p.cout;
    let ox = pix % p.ow;
    let oy = pix / p.ow;
    var acc = bias[co];
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.stride + ky) - i32(p.pad_top);
        if (iy < 0 || iy >= i32(p.ih)) { continue; }
        for (var kx = 0u; kx < p.k; kx++) {
            let ix = i32(ox * p.stride + kx) - i32(p.pad_left);
            if (ix < 0 || ix >= i32(p.iw)) { continue; }
            let at = (u32(iy) * p.iw + u32(ix)) * p.cin;
            let wat = (ky * p.k + kx) * p.cin * p.cout + co;
            for (var ci = 0u; ci < p.cin; ci++) {
                acc += src[at + ci] * weight[wat + ci * p.cout];
            }
        }
    }
    dst[i] = activate(acc, p.act);
}

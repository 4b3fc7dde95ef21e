// Depthwise convolution, weights [ky][kx][c], TensorFlow SAME padding given explicitly;
// accumulates in the CPU path's order (bias, then ky, kx). Activation 0 none, 1 ReLU, 2 ReLU6.
struct Params {
    ih: u32, iw: u32, c: u32, oh: u32,
    ow: u32, k: u32, stride: u32, pad_top: u32,
    pad_left: u32, act: u32, _a: u32, _b: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> weight: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= p.oh * p.ow * p.c) { return; }
    let ch = i % p.c;
    let pix = i / p.c;
    let ox = pix % p.ow;
    let oy = pix / p.ow;
    var acc = bias[ch];
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.stride + ky) - i32(p.pad_top);
        if (iy < 0 || iy >= i32(p.ih)) { continue; }
        for (var kx = 0u; kx < p.k; kx++) {
            let ix = i32(ox * p.stride + kx) - i32(p.pad_left);
            if (ix < 0 || ix >= i32(p.iw)) { continue; }
            acc += src[(u32(iy) * p.iw + u32(ix)) * p.c + ch] * weight[(ky * p.k + kx) * p.c + ch];
        }
    }
    if (p.act == 1u) { acc = max(acc, 0.0); }
    if (p.act == 2u) { acc = clamp(acc, 0.0, 6.0); }
    dst[i] = acc;
}

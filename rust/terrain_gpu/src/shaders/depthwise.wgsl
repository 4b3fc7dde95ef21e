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

fn store(pix: u32, ch: u32, v: f32) {
    if (ch >= p.c) { return; }
    var a = v;
    if (p.act == 1u) { a = max(a, 0.0); }
    if (p.act == 2u) { a = clamp(a, 0.0, 6.0); }
    dst[pix * p.c + ch] = a;
}

// Each invocation: one output pixel, 4 channels.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let blocks = (p.c + 3u) / 4u;
    if (i >= p.oh * p.ow * blocks) { return; }
    let c0 = (i % blocks) * 4u;
    let pix = i / blocks;
    let ox = pix % p.ow;
    let oy = pix / p.ow;
    // Channels past the end read channel 0: valid memory, never stored.
    var ch: vec4<u32>;
    for (var c = 0u; c < 4u; c++) { ch[c] = select(0u, c0 + c, c0 + c < p.c); }
    var acc = vec4<f32>(bias[ch.x], bias[ch.y], bias[ch.z], bias[ch.w]);
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.stride + ky) - i32(p.pad_top);
        if (iy < 0 || iy >= i32(p.ih)) { continue; }
        for (var kx = 0u; kx < p.k; kx++) {
            let ix = i32(ox * p.stride + kx) - i32(p.pad_left);
            if (ix < 0 || ix >= i32(p.iw)) { continue; }
            let at = (u32(iy) * p.iw + u32(ix)) * p.c;
            let w = (ky * p.k + kx) * p.c;
            acc += vec4<f32>(src[at + ch.x], src[at + ch.y], src[at + ch.z], src[at + ch.w]) * vec4<f32>(weight[w + ch.x], weight[w + ch.y], weight[w + ch.z], weight[w + ch.w]);
        }
    }
    store(pix, c0, acc.x);
    store(pix, c0 + 1u, acc.y);
    store(pix, c0 + 2u, acc.z);
    store(pix, c0 + 3u, acc.w);
}

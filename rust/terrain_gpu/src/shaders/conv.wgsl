// Direct convolution on channels-last maps, weights [ky][kx][cin][cout]; padding given explicitly (TensorFlow SAME or none). Activation: 0 none,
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

fn store(pix: u32, co: u32, acc: f32) {
    if (co < p.cout) { dst[pix * p.cout + co] = activate(acc, p.act); }
}

// Each invocation: one output pixel, 4 output channels (neighbouring weights, one input read).
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let col_blocks = (p.cout + 3u) / 4u;
    if (i >= p.oh * p.ow * col_blocks) { return; }
    let c0 = (i % col_blocks) * 4u;
    let pix = i / col_blocks;
    let ox = pix % p.ow;
    let oy = pix / p.ow;
    // Channels past the end read channel 0: valid memory, never stored.
    var cols: vec4<u32>;
    for (var c = 0u; c < 4u; c++) { cols[c] = select(0u, c0 + c, c0 + c < p.cout); }
    var acc = vec4<f32>(bias[cols.x], bias[cols.y], bias[cols.z], bias[cols.w]);
    for (var ky = 0u; ky < p.k; ky++) {
        let iy = i32(oy * p.stride + ky) - i32(p.pad_top);
        if (iy < 0 || iy >= i32(p.ih)) { continue; }
        for (var kx = 0u; kx < p.k; kx++) {
            let ix = i32(ox * p.stride + kx) - i32(p.pad_left);
            if (ix < 0 || ix >= i32(p.iw)) { continue; }
            let at = (u32(iy) * p.iw + u32(ix)) * p.cin;
            let wat = (ky * p.k + kx) * p.cin * p.cout;
            for (var ci = 0u; ci < p.cin; ci++) {
                let w = wat + ci * p.cout;
                acc += src[at + ci] * vec4<f32>(weight[w + cols.x], weight[w + cols.y], weight[w + cols.z], weight[w + cols.w]);
            }
        }
    }
    store(pix, c0, acc.x);
    store(pix, c0 + 1u, acc.y);
    store(pix, c0 + 2u, acc.z);
    store(pix, c0 + 3u, acc.w);
}

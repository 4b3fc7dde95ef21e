// 1x1 convolution as a GEMM: dst[rows x cout] = src[rows x cin] . weight[cin x cout] + bias,
// then the activation (0 none, 1 ReLU, 2 ReLU6), then (MBConv skip) + res. Each invocation
// computes a 4 x 4 block (4 pixels x 4 output channels) in registers: no shared memory and no
// barriers, which suits software Vulkan (lavapipe) and GPUs alike; neighbouring invocations
// read neighbouring weights.
struct Params { rows: u32, cin: u32, cout: u32, act: u32, residual: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> weight: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read> res: array<f32>;
@group(0) @binding(5) var<storage, read_write> dst: array<f32>;

fn finish(row: u32, col: u32, acc: f32) {
    if (row >= p.rows || col >= p.cout) { return; }
    var v = acc + bias[col];
    if (p.act == 1u) { v = max(v, 0.0); }
    if (p.act == 2u) { v = clamp(v, 0.0, 6.0); }
    if (p.residual == 1u) { v += res[row * p.cout + col]; }
    dst[row * p.cout + col] = v;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    let col_blocks = (p.cout + 3u) / 4u;
    let row_blocks = (p.rows + 3u) / 4u;
    if (i >= col_blocks * row_blocks) { return; }
    let c0 = (i % col_blocks) * 4u;
    let r0 = (i / col_blocks) * 4u;
    // Rows past the end read row 0 and columns past the end column 0: valid memory, results
    // never stored.
    var rows: vec4<u32>;
    for (var r = 0u; r < 4u; r++) { rows[r] = select(0u, (r0 + r) * p.cin, r0 + r < p.rows); }
    var cols: vec4<u32>;
    for (var c = 0u; c < 4u; c++) { cols[c] = select(0u, c0 + c, c0 + c < p.cout); }
    var a0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    for (var k = 0u; k < p.cin; k++) {
        let wk = k * p.cout;
        let w = vec4<f32>(weight[wk + cols.x], weight[wk + cols.y], weight[wk + cols.z], weight[wk + cols.w]);
        a0 += src[rows.x + k] * w;
        a1 += src[rows.y + k] * w;
        a2 += src[rows.z + k] * w;
        a3 += src[rows.w + k] * w;
    }
    for (var c = 0u; c < 4u; c++) {
        finish(r0, c0 + c, a0[c]);
        finish(r0 + 1u, c0 + c, a1[c]);
        finish(r0 + 2u, c0 + c, a2[c]);
        finish(r0 + 3u, c0 + c, a3[c]);
    }
}

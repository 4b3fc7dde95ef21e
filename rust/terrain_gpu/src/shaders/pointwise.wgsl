// 1x1 convolution as a tiled GEMM: dst[rows x cout] = src[rows x cin] . weight[cin x cout]
// + bias, then the activation (0 none, 1 ReLU, 2 ReLU6), then (MBConv skip) + res.
struct Params { rows: u32, cin: u32, cout: u32, act: u32, residual: u32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> weight: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read> res: array<f32>;
@group(0) @binding(5) var<storage, read_write> dst: array<f32>;

const T: u32 = 16u;
var<workgroup> ta: array<f32, 256>; // [row][k] of src
var<workgroup> tb: array<f32, 256>; // [k][col] of weight

@compute @workgroup_size(16, 16)
fn main(@builtin(local_invocation_id) l: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    let row = wg.y * T + l.y;
    let col = wg.x * T + l.x;
    var acc = 0.0;
    let tiles = (p.cin + T - 1u) / T;
    for (var t = 0u; t < tiles; t++) {
        let ka = t * T + l.x;
        var a = 0.0;
        if (row < p.rows && ka < p.cin) { a = src[row * p.cin + ka]; }
        ta[l.y * T + l.x] = a;
        let kb = t * T + l.y;
        var b = 0.0;
        if (kb < p.cin && col < p.cout) { b = weight[kb * p.cout + col]; }
        tb[l.y * T + l.x] = b;
        workgroupBarrier();
        for (var kk = 0u; kk < T; kk++) {
            acc += ta[l.y * T + kk] * tb[kk * T + l.x];
        }
        workgroupBarrier();
    }
    if (row < p.rows && col < p.cout) {
        var v = acc + bias[col];
        if (p.act == 1u) { v = max(v, 0.0); }
        if (p.act == 2u) { v = clamp(v, 0.0, 6.0); }
        if (p.residual == 1u) { v += res[row * p.cout + col]; }
        dst[row * p.cout + col] = v;
    }
}

// The head's last step per feature cell. `scores` (the pointwise GEMM of the standardised
// features z with [head weights | prototypes]) holds per cell k logits (bias included) and m
// dot products z.p. Out per cell: softmax of the logits, then novelty: sqrt(min over
// prototypes of |z|^2 + |p|^2 - 2 z.p, clamped at 0) / scale, as terrain_learn computes it.
struct Params { cells: u32, dim: u32, k: u32, m: u32, scale: f32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> z: array<f32>;
@group(0) @binding(2) var<storage, read> scores: array<f32>;
@group(0) @binding(3) var<storage, read> pn: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let cell = gid.x + gid.y * nwg.x * 64u;
    if (cell >= p.cells) { return; }
    let s = cell * (p.k + p.m);
    let o = cell * (p.k + 1u);
    var top = -3.40282347e38;
    for (var c = 0u; c < p.k; c++) { top = max(top, scores[s + c]); }
    var sum = 0.0;
    for (var c = 0u; c < p.k; c++) {
        let e = exp(scores[s + c] - top);
        out[o + c] = e;
        sum += e;
    }
    for (var c = 0u; c < p.k; c++) { out[o + c] = out[o + c] / sum; }
    if (p.m == 0u) {
        out[o + p.k] = bitcast<f32>(0x7f800000u);
        return;
    }
    var zn = 0.0;
    for (var j = 0u; j < p.dim; j++) {
        let v = z[cell * p.dim + j];
        zn += v * v;
    }
    var best = bitcast<f32>(0x7f800000u);
    for (var q = 0u; q < p.m; q++) {
        best = min(best, zn + pn[q] - 2.0 * scores[s + p.k + q]);
    }
    out[o + p.k] = sqrt(max(best, 0.0)) / p.scale;
}

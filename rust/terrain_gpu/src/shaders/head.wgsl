// The perceptron head and novelty on every feature cell, as terrain_learn computes them:
// softmax(bias + sum_j w_cj (x_j - mean_j) / std_j), and novelty = sqrt(min over prototypes of
// |z|^2 + |p|^2 - 2 z.p, clamped at 0) / scale with z the standardised features.
// hp layout: mean[dim], std[dim], w[k][dim], bias[k], prototypes[m][dim], |p|^2[m].
// out per cell: k probabilities, then novelty.
struct Params { cells: u32, dim: u32, k: u32, m: u32, scale: f32, _a: u32, _b: u32, _c: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> feat: array<f32>;
@group(0) @binding(2) var<storage, read> hp: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let cell = gid.x + gid.y * nwg.x * 64u;
    if (cell >= p.cells) { return; }
    let x = cell * p.dim;
    let o = cell * (p.k + 1u);
    let w0 = 2u * p.dim;
    let b0 = w0 + p.k * p.dim;
    let p0 = b0 + p.k;
    let n0 = p0 + p.m * p.dim;
    var top = -3.40282347e38;
    for (var c = 0u; c < p.k; c++) {
        var s = 0.0;
        for (var j = 0u; j < p.dim; j++) {
            s += hp[w0 + c * p.dim + j] * (feat[x + j] - hp[j]) / hp[p.dim + j];
        }
        let z = hp[b0 + c] + s;
        out[o + c] = z;
        top = max(top, z);
    }
    var sum = 0.0;
    for (var c = 0u; c < p.k; c++) {
        let e = exp(out[o + c] - top);
        out[o + c] = e;
        sum += e;
    }
    for (var c = 0u; c < p.k; c++) {
        out[o + c] = out[o + c] / sum;
    }
    if (p.m == 0u) {
        out[o + p.k] = bitcast<f32>(0x7f800000u);
        return;
    }
    var zn = 0.0;
    for (var j = 0u; j < p.dim; j++) {
        let z = (feat[x + j] - hp[j]) / hp[p.dim + j];
        zn += z * z;
    }
    var best = bitcast<f32>(0x7f800000u);
    for (var q = 0u; q < p.m; q++) {
        var dot = 0.0;
        for (var j = 0u; j < p.dim; j++) {
            dot += ((feat[x + j] - hp[j]) / hp[p.dim + j]) * hp[p0 + q * p.dim + j];
        }
        best = min(best, zn + hp[n0 + q] - 2.0 * dot);
    }
    out[o + p.k] = sqrt(max(best, 0.0)) / p.scale;
}

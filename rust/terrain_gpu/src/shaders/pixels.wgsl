// Per pixel: the cells' probabilities and novelty interpolated bilinearly (the CPU's
// FeatureGrid::bilinear, corner order kept), argmax (the last of equal maxima, as Rust's
// max_by), and abstention. out, planar over the pixels: label (class id as f32), confidence,
// novelty, then one plane per class.
struct Params {
    width: u32, height: u32, rows: u32, cols: u32,
    k: u32, stride: f32, offset: f32, min_conf: f32,
    max_nov: f32, _a: u32, _b: u32, _c: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> cells: array<f32>;
@group(0) @binding(2) var<storage, read> classes: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let px = gid.x + gid.y * nwg.x * 64u;
    let n = p.width * p.height;
    if (px >= n) { return; }
    let u = f32(px % p.width);
    let v = f32(px / p.width);
    let gx = clamp((u - p.offset) / p.stride, 0.0, f32(p.cols - 1u));
    let gy = clamp((v - p.offset) / p.stride, 0.0, f32(p.rows - 1u));
    let x0 = u32(floor(gx));
    let y0 = u32(floor(gy));
    let x1 = min(x0 + 1u, p.cols - 1u);
    let y1 = min(y0 + 1u, p.rows - 1u);
    let fx = gx - f32(x0);
    let fy = gy - f32(y0);
    let kk = p.k + 1u;
    let c00 = (y0 * p.cols + x0) * kk;
    let c01 = (y0 * p.cols + x1) * kk;
    let c10 = (y1 * p.cols + x0) * kk;
    let c11 = (y1 * p.cols + x1) * kk;
    let w00 = (1.0 - fx) * (1.0 - fy);
    let w01 = fx * (1.0 - fy);
    let w10 = (1.0 - fx) * fy;
    let w11 = fx * fy;
    var best = 0u;
    var top = -3.40282347e38;
    for (var c = 0u; c <= p.k; c++) {
        var a = 0.0;
        a += w00 * cells[c00 + c];
        a += w01 * cells[c01 + c];
        a += w10 * cells[c10 + c];
        a += w11 * cells[c11 + c];
        if (c < p.k) {
            out[(3u + c) * n + px] = a;
            if (a >= top) { top = a; best = c; }
        } else {
            out[2u * n + px] = a;
        }
    }
    let nov = out[2u * n + px];
    // Abstain::label: untaught (255) above the novelty threshold, else unsure (0) below the
    // confidence, else the class.
    var label = classes[best];
    if (nov > p.max_nov) { label = 255u; } else if (top < p.min_conf) { label = 0u; }
    out[px] = f32(label);
    out[n + px] = top;
}

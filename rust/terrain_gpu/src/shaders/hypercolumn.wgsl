// The hypercolumn's channel blocks, each written into dst (bh x bw x total_c) at channel
// offset off_c, exactly as terrain_features::backbone assembles them on the CPU:
// pool_into (a finer tap averaged over f x f blocks), copy_into (the base tap), upsample_into
// (a coarser tap bilinearly resampled, cell centres matched).
struct Params {
    bh: u32, bw: u32, total_c: u32, off_c: u32,
    sh: u32, sw: u32, sc: u32, f: u32,
    stride_base: u32, stride_src: u32, _a: u32, _b: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

fn index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

@compute @workgroup_size(64)
fn pool_into(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i >= p.bh * p.bw * p.sc) { return; }
    let c = i % p.sc;
    let pix = i / p.sc;
    let x = pix % p.bw;
    let y = pix / p.bw;
    var s = 0.0;
    var n = 0.0;
    for (var fy = y * p.f; fy < min((y + 1u) * p.f, p.sh); fy++) {
        for (var fx = x * p.f; fx < min((x + 1u) * p.f, p.sw); fx++) {
            s += src[(fy * p.sw + fx) * p.sc + c];
            n += 1.0;
        }
    }
    dst[pix * p.total_c + p.off_c + c] = s / max(n, 1.0);
}

@compute @workgroup_size(64)
fn copy_into(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i >= p.bh * p.bw * p.sc) { return; }
    dst[(i / p.sc) * p.total_c + p.off_c + i % p.sc] = src[i];
}

fn centre(j: u32, s: u32) -> f32 {
    return f32(s) * f32(j) + (f32(s) - 1.0) / 2.0;
}

fn coord(j: u32, n: u32) -> f32 {
    return clamp((centre(j, p.stride_base) - (f32(p.stride_src) - 1.0) / 2.0) / f32(p.stride_src), 0.0, f32(n - 1u));
}

@compute @workgroup_size(64)
fn upsample_into(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = index(gid, nwg);
    if (i >= p.bh * p.bw * p.sc) { return; }
    let c = i % p.sc;
    let pix = i / p.sc;
    let x = pix % p.bw;
    let y = pix / p.bw;
    let gy = coord(y, p.sh);
    let y0 = u32(floor(gy));
    let fy = gy - floor(gy);
    let y1 = min(y0 + 1u, p.sh - 1u);
    let gx = coord(x, p.sw);
    let x0 = u32(floor(gx));
    let fx = gx - floor(gx);
    let x1 = min(x0 + 1u, p.sw - 1u);
    let a00 = src[(y0 * p.sw + x0) * p.sc + c];
    let a01 = src[(y0 * p.sw + x1) * p.sc + c];
    let a10 = src[(y1 * p.sw + x0) * p.sc + c];
    let a11 = src[(y1 * p.sw + x1) * p.sc + c];
    dst[pix * p.total_c + p.off_c + c] = (1.0 - fy) * ((1.0 - fx) * a00 + fx * a01) + fy * ((1.0 - fx) * a10 + fx * a11);
}

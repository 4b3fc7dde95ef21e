// 2x2 max-pooling, stride 2; a trailing odd row or column is dropped (as the CPU path).
struct Params { iw: u32, c: u32, oh: u32, ow: u32 }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= p.oh * p.ow * p.c) { return; }
    let ch = i % p.c;
    let pix = i / p.c;
    let x = 2u * (pix % p.ow);
    let y = 2u * (pix / p.ow);
    var m = src[(y * p.iw + x) * p.c + ch];
    m = max(m, src[(y * p.iw + x + 1u) * p.c + ch]);
    m = max(m, src[((y + 1u) * p.iw + x) * p.c + ch]);
    m = max(m, src[((y + 1u) * p.iw + x + 1u) * p.c + ch]);
    dst[i] = m;
}

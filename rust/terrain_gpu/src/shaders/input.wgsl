// The frame's RGB bytes (packed four to a u32) to the network's input map: (v - sub) * mul per
// channel. EfficientNet-Lite0: sub 127, mul 1/128 (exactly its (v - 127) / 128); the paper's
// net: sub = its mean RGB, mul 1.
struct Params { n: u32, _a: u32, _b: u32, _c: u32, sub: vec4<f32>, mul: vec4<f32> }

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= p.n) { return; }
    let v = f32((src[i / 4u] >> (8u * (i % 4u))) & 255u);
    let c = i % 3u;
    dst[i] = (v - p.sub[c]) * p.mul[c];
}

//! Edge-aware smoothing of class probabilities over a frame's superpixels: the probabilities
//! `x` minimising Σ_s n_s |x_s − q_s|² + λ Σ_(s,t touching) w_st |x_s − x_t|², with q the
//! head's, n_s the segment's size, and w_st their shared boundary times exp(−|Δlab|²/σ²). Alike
//! touching segments pull each other's labels together; segments across a colour edge do not,
//! so labels follow image edges (a graph form of the guided and bilateral filters). The
//! system is symmetric positive definite; conjugate gradients solve it, one class at a time.
//! Each segment's probabilities still sum to one (the all-ones vector solves the system for
//! all-ones data).

use crate::frame::Regions;
use rayon::prelude::*;

/// Weight of each touching pair ([`Regions::edges`] order): shared boundary length ×
/// exp(−|Δlab|²/σ²), and with `feature_scale` > 0 also × exp(−|Δz|²/τ), z the descriptors
/// standardised over the frame, |Δz|² per value: alike in colour and in what the ConvNet sees.
pub fn edge_weights(regions: &Regions, colour_scale: f32, feature_scale: f32) -> Vec<f64> {
    let n = regions.count().max(1);
    let sigma2 = (colour_scale as f64).powi(2).max(1e-12);
    let d = regions.dim;
    let inv_std: Vec<f64> = if feature_scale > 0.0 {
        let (mut mean, mut sq) = (vec![0.0f64; d], vec![0.0f64; d]);
        for s in 0..regions.count() {
            for (j, &v) in regions.descriptor(s).iter().enumerate() {
                mean[j] += v as f64;
                sq[j] += (v as f64) * (v as f64);
            }
        }
        (0..d).map(|j| 1.0 / (sq[j] / n as f64 - (mean[j] / n as f64).powi(2)).max(1e-6).sqrt()).collect()
    } else {
        Vec::new()
    };
    regions
        .edges
        .par_chunks(EDGES_TOGETHER)
        .flat_map_iter(|edges| {
            let z2 = if feature_scale > 0.0 {
                descriptor_distances(regions, edges, &inv_std)
            } else {
                [0.0; EDGES_TOGETHER]
            };
            edges.iter().zip(z2).map(move |(&(a, b, len), z2)| {
                let (la, lb) = (regions.mean_lab[a as usize], regions.mean_lab[b as usize]);
                let d2: f64 = (0..3).map(|i| ((la[i] - lb[i]) as f64).powi(2)).sum();
                let mut w = len as f64 * (-d2 / sigma2).exp();
                if feature_scale > 0.0 {
                    w *= (-(z2 / d as f64) / feature_scale as f64).exp();
                }
                w
            })
        })
        .collect()
}

/// Edges whose descriptor distances are summed side by side: each edge's sum is one long chain
/// of dependent adds, so one at a time waits on every add's latency.
const EDGES_TOGETHER: usize = 4;

/// Per edge of `edges` (at most [`EDGES_TOGETHER`]), Σ_j ((x_j − y_j)·inv_std_j)² over its two
/// segments' descriptors, each sum in the order of j as one edge alone would add it (the same
/// bits); lanes past the last edge repeat the first and are not used.
fn descriptor_distances(regions: &Regions, edges: &[(u32, u32, f32)], inv_std: &[f64]) -> [f64; EDGES_TOGETHER] {
    let pick = |e: usize| edges.get(e).unwrap_or(&edges[0]);
    let a: [&[f32]; EDGES_TOGETHER] = std::array::from_fn(|e| regions.descriptor(pick(e).0 as usize));
    let b: [&[f32]; EDGES_TOGETHER] = std::array::from_fn(|e| regions.descriptor(pick(e).1 as usize));
    let mut z2 = [0.0f64; EDGES_TOGETHER];
    for (j, s) in inv_std.iter().enumerate() {
        for e in 0..EDGES_TOGETHER {
            z2[e] += ((a[e][j] - b[e][j]) as f64 * s).powi(2);
        }
    }
    z2
}

/// Each segment's summed edge weight.
fn degrees(regions: &Regions, weights: &[f64]) -> Vec<f64> {
    let mut degree = vec![0.0f64; regions.count()];
    for (&(a, b, _), &w) in regions.edges.iter().zip(weights) {
        degree[a as usize] += w;
        degree[b as usize] += w;
    }
    degree
}

/// `out = diag·x − λ·W·x` over the graph: the systems' matrix applied, `coupling` holding λ·w
/// per edge (multiplied once, not on every iteration: the same products, so the same bits).
fn apply_system(regions: &Regions, coupling: &[f64], diag: &[f64], x: &[f64], out: &mut [f64]) {
    out.iter_mut().zip(diag.iter().zip(x)).for_each(|(o, (d, x))| *o = d * x);
    for (&(a, b, _), &c) in regions.edges.iter().zip(coupling) {
        let (a, b) = (a as usize, b as usize);
        out[a] -= c * x[b];
        out[b] -= c * x[a];
    }
}

/// Smooths `probs` (segments × k, row-major) in place.
pub fn smooth(regions: &Regions, probs: &mut [f32], k: usize, strength: f32, colour_scale: f32, feature_scale: f32) {
    let n = regions.count();
    if strength <= 0.0 || n < 2 || regions.edges.is_empty() {
        return;
    }
    let weights = edge_weights(regions, colour_scale, feature_scale);
    let degree = degrees(regions, &weights);
    // Scale-free strength: boundary weights relative to the mean degree, sizes to the mean size.
    let mean_degree = degree.iter().sum::<f64>() / n as f64;
    if mean_degree <= 0.0 {
        return;
    }
    let mean_size = regions.size.iter().sum::<f32>() as f64 / n as f64;
    let lambda = strength as f64 / mean_degree;
    let data: Vec<f64> = regions.size.iter().map(|&s| s as f64 / mean_size).collect();
    let diag: Vec<f64> = data.iter().zip(&degree).map(|(d, g)| d + lambda * g).collect();
    let coupling: Vec<f64> = weights.iter().map(|w| lambda * w).collect();
    let apply = |x: &[f64], out: &mut [f64]| apply_system(regions, &coupling, &diag, x, out);
    let solved = solve_per_class(k, &diag, &apply, |c| {
        let rhs = (0..n).map(|s| data[s] * probs[s * k + c] as f64).collect();
        (rhs, (0..n).map(|s| probs[s * k + c] as f64).collect())
    });
    probs.copy_from_slice(&solved);
}

/// One system per class (`system(c)`: its right-hand side and starting point), all with the
/// matrix `apply` of diagonal `diag`, solved side by side (they are independent); the solutions
/// clamped to probabilities, segments × `k` row-major.
fn solve_per_class(
    k: usize,
    diag: &[f64],
    apply: &(dyn Fn(&[f64], &mut [f64]) + Sync),
    system: impl Fn(usize) -> (Vec<f64>, Vec<f64>) + Sync,
) -> Vec<f32> {
    let solved: Vec<Vec<f64>> = (0..k)
        .into_par_iter()
        .map(|c| {
            let (rhs, start) = system(c);
            conjugate_gradients(apply, &rhs, diag, start)
        })
        .collect();
    let mut out = vec![0.0f32; diag.len() * k];
    for (c, x) in solved.iter().enumerate() {
        for (s, v) in x.iter().enumerate() {
            out[s * k + c] = v.clamp(0.0, 1.0) as f32;
        }
    }
    out
}

/// Labels spread from stroked segments over the graph of alike touching segments (harmonic
/// label propagation, Zhu et al. 2003): `seeds[s]` is the index of the class stroked in
/// segment s. Returns per segment the spread probabilities (segments × k); a segment no
/// stroke reaches keeps about 1/k each, so it is not taken as sure of anything.
pub fn propagate(
    regions: &Regions,
    seeds: &[Option<usize>],
    k: usize,
    colour_scale: f32,
    feature_scale: f32,
) -> Vec<f32> {
    let n = regions.count();
    let weights = edge_weights(regions, colour_scale, feature_scale);
    let degree = degrees(regions, &weights);
    let mean_degree = (degree.iter().sum::<f64>() / n.max(1) as f64).max(1e-12);
    // Seeds held by a strong data term, the rest by a faint one towards 1/k.
    let data: Vec<f64> = seeds.iter().map(|s| if s.is_some() { 1e3 } else { 1e-3 } * mean_degree).collect();
    let diag: Vec<f64> = data.iter().zip(&degree).map(|(d, g)| d + g).collect();
    let apply = |x: &[f64], out: &mut [f64]| apply_system(regions, &weights, &diag, x, out);
    solve_per_class(k, &diag, &apply, |c| {
        let target: Vec<f64> = seeds.iter().map(|s| s.map_or(1.0 / k as f64, |x| (x == c) as u8 as f64)).collect();
        (target.iter().zip(&data).map(|(t, d)| t * d).collect(), target)
    })
}

/// Jacobi-preconditioned conjugate gradients from `x`, to a relative residual of 1e-6.
fn conjugate_gradients(
    apply: &(dyn Fn(&[f64], &mut [f64]) + Sync),
    b: &[f64],
    diag: &[f64],
    mut x: Vec<f64>,
) -> Vec<f64> {
    let n = b.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
    let mut ax = vec![0.0; n];
    apply(&x, &mut ax);
    let mut r: Vec<f64> = b.iter().zip(&ax).map(|(b, a)| b - a).collect();
    let mut z: Vec<f64> = r.iter().zip(diag).map(|(r, d)| r / d).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let stop = 1e-12 * dot(b, b).max(1e-30);
    let mut ap = vec![0.0; n];
    for _ in 0..500 {
        if dot(&r, &r) <= stop {
            break;
        }
        apply(&p, &mut ap);
        let alpha = rz / dot(&p, &ap);
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        z.iter_mut().zip(r.iter().zip(diag)).for_each(|(z, (r, d))| *z = r / d);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.iter_mut().zip(&z).for_each(|(p, z)| *p = z + beta * *p);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recipe::RegionRecipe;
    use crate::superpixels::Superpixels;

    /// A chain of four one-pixel segments: 0-1 alike, 1-2 across a strong colour edge, 2-3 alike.
    fn chain() -> Regions {
        Regions {
            recipe: RegionRecipe::default(),
            superpixels: Superpixels { width: 4, height: 1, factor: 1, label: vec![0, 1, 2, 3], count: 4 },
            descriptors: vec![0.0; 4],
            dim: 1,
            size: vec![1.0; 4],
            mean_lab: vec![[50.0, 0.0, 0.0], [50.0, 0.0, 0.0], [90.0, 0.0, 0.0], [90.0, 0.0, 0.0]],
            edges: vec![(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)],
        }
    }

    #[test]
    fn alike_neighbours_agree_and_an_edge_holds() {
        let r = chain();
        // Segment 1 is a wrong vote among alike neighbours; the edge between 1 and 2 is strong.
        let mut p = vec![0.9, 0.1, 0.2, 0.8, 0.1, 0.9, 0.1, 0.9];
        smooth(&r, &mut p, 2, 30.0, 10.0, 0.0);
        assert!(p[2] > 0.5, "segment 1 follows segment 0, its like: {p:?}");
        assert!(p[5] > 0.85 && p[7] > 0.85, "the far side of the edge keeps its label: {p:?}");
        for s in 0..4 {
            assert!((p[2 * s] + p[2 * s + 1] - 1.0).abs() < 1e-4, "rows still sum to one: {p:?}");
        }
        // Strength 0 leaves them be.
        let mut q = vec![0.9, 0.1, 0.2, 0.8, 0.1, 0.9, 0.1, 0.9];
        smooth(&r, &mut q, 2, 0.0, 10.0, 0.0);
        assert_eq!(q, vec![0.9, 0.1, 0.2, 0.8, 0.1, 0.9, 0.1, 0.9]);
    }
}

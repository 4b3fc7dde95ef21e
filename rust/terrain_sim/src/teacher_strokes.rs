//! Synthetic teacher strokes from the truth, as a person paints them: short 5 px wide bars,
//! each inside one region, spread over every surface that covers a fair part of the view, in all
//! at most `budget` of the pixels. Mask values: 1 for classes the robot may drive on, 2 for
//! those it must avoid, 0 unlabelled.

use crate::scene::Class;

/// The teaching label of a truth class: 1 drivable, 2 obstacle, `None` for sky.
pub fn teach_label(class: u8) -> Option<u8> {
    Class::ALL.get(class as usize)?.drivable().map(|d| if d { 1 } else { 2 })
}

/// Strokes over a `width`-wide class map; deterministic for a given `seed`.
pub fn strokes(class: &[u8], width: usize, budget: f64, seed: u64) -> Vec<u8> {
    strokes_labelled(class, width, budget, seed, teach_label)
}

/// [`strokes`] with another teacher's labels: `label_of(class)` is the mask value a person
/// paints on a truth class (`None`: leave it unpainted).
pub fn strokes_labelled(
    class: &[u8],
    width: usize,
    budget: f64,
    seed: u64,
    label_of: impl Fn(u8) -> Option<u8>,
) -> Vec<u8> {
    let h = class.len() / width;
    let mut mask = vec![0u8; class.len()];
    let mut state = seed;
    let mut rnd = |n: usize| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as usize) % n.max(1)
    };
    let classes: Vec<u8> = (1..Class::ALL.len() as u8)
        .filter(|&c| label_of(c).is_some() && class.iter().filter(|&&x| x == c).count() > 2000)
        .collect();
    if classes.is_empty() || width < 61 || h < 61 {
        return mask;
    }
    let per_class = (budget * class.len() as f64 / classes.len() as f64) as usize;
    for &c in &classes {
        let mut painted = 0;
        for _ in 0..4000 {
            if painted >= per_class {
                break;
            }
            let (x0, y0, len, horizontal) = (rnd(width - 60), rnd(h - 60), 20 + rnd(40), rnd(2) == 0);
            let bar: Vec<usize> = (0..len)
                .flat_map(|t| {
                    (0..5).map(move |k| if horizontal { (y0 + k) * width + x0 + t } else { (y0 + t) * width + x0 + k })
                })
                .collect();
            if painted + bar.len() <= per_class && bar.iter().all(|&p| class[p] == c && mask[p] == 0) {
                let label = label_of(c).expect("only labelled classes are painted");
                bar.iter().for_each(|&p| mask[p] = label);
                painted += bar.len();
            }
        }
    }
    mask
}

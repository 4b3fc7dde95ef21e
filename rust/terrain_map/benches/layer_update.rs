//! The cost map's layers (`fusion,inflation`, the node's default) per frame on the node's
//! default map (15 m at 5 cm/cell): the map kept and redone only where the grid changed
//! (`LayerStack::update`, each layer's bounds) against the whole map made afresh
//! (`LayerStack::costs`), in the same run on the same frames, with the maps checked equal.
//! A frame is a camera's footprint of stereo heights and classifier votes (a 60° wedge 1-8 m
//! ahead, a few boxes in it), the robot driving 0.1 m a frame (1 m/s at 10 Hz: the window
//! moves two cells a frame) or standing still.
//!   cargo bench -p terrain_map --bench layer_update

use std::time::{Duration, Instant};
use terrain_core::rng::Rng;
use terrain_map::fusion::ClassifierVote;
use terrain_map::layers::{KeptCosts, LayerParams, LayerStack};
use terrain_map::rolling_grid::RollingGrid;

const FRAMES: usize = 100;

/// One frame's evidence from the robot at (`x`, 0) facing +x.
fn add_frame(g: &mut RollingGrid, x: f64, rng: &mut Rng) {
    for _ in 0..6000 {
        let (r, bearing) = (rng.uniform(1.0, 8.0), rng.uniform(-0.52, 0.52));
        let (px, py) = (x + r * bearing.cos(), r * bearing.sin());
        // Boxes every 3 m along the way, 40 cm wide, beside the track.
        let in_box = (px.rem_euclid(3.0) < 0.4) && (py - 1.0).abs() < 0.2;
        let h = if in_box { 0.3 } else { rng.uniform(-0.02, 0.03) } as f32;
        g.add_stereo(px, py, h, r);
        let vote = if in_box { ClassifierVote::class(100, 0.9) } else { ClassifierVote::class(0, 0.8) };
        g.add_vote(px, py, vote, r);
    }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() {
    let stack = LayerStack::parse("fusion,inflation").unwrap();
    let p = LayerParams::default();
    println!("cost map layers {:?}, 15 m at 0.05 m/cell (300x300), {FRAMES} frames, one thread", stack.names());
    for (label, speed_m) in [("driving 0.1 m a frame", 0.1), ("standing", 0.0)] {
        let (mut rng, mut g, mut kept) = (Rng::new(37), RollingGrid::new(15.0, 0.05, 0.0, 0.0), KeptCosts::default());
        let (mut fresh_t, mut kept_t) = (Vec::new(), Vec::new());
        for f in 0..FRAMES {
            let x = f as f64 * speed_m;
            g.recenter(x, 0.0);
            add_frame(&mut g, x, &mut rng);
            let changes = g.take_changes();
            let t = Instant::now();
            let fresh = stack.costs(&g, &p);
            fresh_t.push(t.elapsed());
            let t = Instant::now();
            let redone = stack.update(&g, &p, &changes, &mut kept);
            kept_t.push(t.elapsed());
            assert_eq!(redone, fresh.as_slice(), "frame {f}: the kept map differs");
        }
        // The first frame makes the whole map either way.
        let (a, b) = (median(fresh_t[1..].to_vec()), median(kept_t[1..].to_vec()));
        println!(
            "  {label}: whole map {:.2} ms, kept and redone {:.2} ms (median a frame): {:.2}x",
            a.as_secs_f64() * 1e3,
            b.as_secs_f64() * 1e3,
            a.as_secs_f64() / b.as_secs_f64()
        );
    }
}

//! The keyed random stream of training (every draw a function of seed, iteration, subset and
//! index): the project's one RNG, `terrain_core::rng`.

pub use terrain_core::rng::Rng;

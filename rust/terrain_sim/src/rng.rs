//! The simulator's randomness: the project's one RNG (`terrain_core::rng`, started unmixed as
//! the scenes always were) and a stateless hash of lattice coordinates for value noise.

pub use terrain_core::rng::Rng;

/// A stateless hash of lattice coordinates (for value noise), mixing in the texture seed.
pub fn hash3(x: i64, y: i64, z: i64, seed: u64) -> u64 {
    let mut h = seed ^ 0x51_7CC1_B727_220A;
    for v in [x, y, z] {
        h ^= (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 32;
    }
    h
}

//! The project's one random stream: SplitMix64 (tiny, fast, the same on every platform), so a
//! seed always gives the same scene, the same training draws and the same protocol strokes.
//! Keyed streams make every draw a function of (seed, key): a resumed training run draws
//! exactly what the uninterrupted one would have.

#[derive(Debug, Clone)]
pub struct Rng(u64);

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(mix(seed ^ GOLDEN))
    }

    /// The stream whose state starts at `seed` ^ golden ratio, unmixed: the simulator's scenes
    /// were generated from it, and keep being so.
    pub fn unmixed(seed: u64) -> Rng {
        Rng(seed ^ GOLDEN)
    }

    /// The stream for one key under `seed`.
    pub fn keyed(seed: u64, key: &[u64]) -> Rng {
        Rng::new(key.iter().fold(mix(seed), |h, &k| mix(h ^ mix(k.wrapping_add(GOLDEN)))))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix(self.0)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.unit()).cos()
    }

    /// A Fisher–Yates shuffle of `v`.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_fixed_functions_of_their_seed() {
        // SplitMix64's published first output for state 0 + golden: 0xe220a8397b1dcdaf.
        assert_eq!(Rng(0).next_u64(), 0xe220_a839_7b1d_cdaf);
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        assert_eq!((a.next_u64(), a.unit()), (b.next_u64(), b.unit()));
        assert_ne!(Rng::keyed(7, &[1]).next_u64(), Rng::keyed(7, &[2]).next_u64());
        let mut r = Rng::new(1);
        let n = 20_000;
        let (mut m, mut s) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            m += x;
            s += x * x;
        }
        let (m, v) = (m / n as f64, s / n as f64 - (m / n as f64).powi(2));
        assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.05, "mean {m}, variance {v}");
    }
}

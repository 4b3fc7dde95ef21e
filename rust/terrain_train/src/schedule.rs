//! §3.1.1's optimisation schedule. "The learning rate is calculated according to the formula
//! 0.05·√(batch size)/√128 and multiplied by 0.96 each iteration, which consist of 4 datasets":
//! an iteration here is one pass over each of the 4 augmented subsets (§3.1.2), i.e. four
//! epochs of the source images, each with fresh random transformations; the rate is constant
//! within an iteration.

/// SGD momentum (§3.1.1).
pub const MOMENTUM: f64 = 0.08;
/// Images per batch (§3.1.1: "batches of 64").
pub const BATCH: usize = 64;
/// Augmented subsets per iteration (§3.1.2).
pub const SUBSETS: usize = 4;
/// Learning-rate decay per iteration.
pub const DECAY: f64 = 0.96;

/// The learning rate of iteration `iteration` (0-based) for batches of `batch`.
pub fn learning_rate(batch: usize, iteration: usize) -> f64 {
    0.05 * (batch as f64).sqrt() / 128f64.sqrt() * DECAY.powi(iteration as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_formula() {
        // Batch 64: 0.05 · 8 / 11.3137 = 0.0353553.
        assert!((learning_rate(64, 0) - 0.035_355_34).abs() < 1e-7);
        assert!((learning_rate(128, 0) - 0.05).abs() < 1e-12);
        for i in 0..50 {
            let want = 0.05 * (64f64 / 128.0).sqrt() * 0.96f64.powi(i as i32);
            assert!((learning_rate(64, i) - want).abs() < 1e-15);
            if i > 0 {
                assert!((learning_rate(64, i) / learning_rate(64, i - 1) - 0.96).abs() < 1e-12);
            }
        }
    }
}

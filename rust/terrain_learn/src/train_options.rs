//! How hard the head is trained: a leaf module, so the recipe (which carries these options) and
//! the head (which trains with them) need not import each other.

#[derive(Debug, Clone, Copy)]
pub struct TrainOptions {
    /// L-BFGS iterations at most (it stops earlier once the gradient vanishes).
    pub iterations: usize,
    /// L2 penalty on the weights (not the biases), per unit of total sample weight.
    pub l2: f32,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { iterations: 12, l2: 1e-2 }
    }
}

//! SGD with momentum as Torch7's `optim.sgd` (what the paper trained with): v ← μ·v + (1 − d)·g
//! (v = g on the first step), θ ← θ − lr·v, the dampening d defaulting to the momentum μ. The
//! velocities live here, in the module's parameter order, so a checkpoint stores them with the
//! parameters and a resumed run continues exactly.

use burn::module::{Module, ModuleMapper, ModuleVisitor, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::backend::{AutodiffBackend, Backend};
use burn::tensor::{Tensor, TensorData};

pub struct MomentumSgd<B: AutodiffBackend> {
    pub momentum: f64,
    pub dampening: f64,
    /// Per float parameter, in visiting order, flattened.
    velocity: Vec<Option<Tensor<B::InnerBackend, 1>>>,
}

struct Step<'a, B: AutodiffBackend> {
    sgd: &'a mut MomentumSgd<B>,
    grads: &'a mut GradientsParams,
    lr: f64,
    index: usize,
}

impl<B: AutodiffBackend> ModuleMapper<B> for Step<'_, B> {
    fn map_float<const D: usize>(&mut self, id: ParamId, tensor: Tensor<B, D>) -> Tensor<B, D> {
        let i = self.index;
        self.index += 1;
        if self.sgd.velocity.len() <= i {
            self.sgd.velocity.resize(i + 1, None);
        }
        let Some(grad) = self.grads.remove::<B::InnerBackend, D>(id) else { return tensor };
        let dims = grad.dims();
        let g = grad.reshape([dims.iter().product::<usize>()]);
        let v = match self.sgd.velocity[i].take() {
            Some(v) => v.mul_scalar(self.sgd.momentum).add(g.mul_scalar(1.0 - self.sgd.dampening)),
            None => g,
        };
        let updated = tensor.inner().sub(v.clone().reshape(dims).mul_scalar(self.lr));
        self.sgd.velocity[i] = Some(v);
        Tensor::from_inner(updated).require_grad()
    }
}

impl<B: AutodiffBackend> MomentumSgd<B> {
    /// Torch7's defaults: dampening = momentum.
    pub fn new(momentum: f64) -> Self {
        MomentumSgd { momentum, dampening: momentum, velocity: Vec::new() }
    }

    pub fn step<M: Module<B>>(&mut self, lr: f64, module: M, mut grads: GradientsParams) -> M {
        module.map(&mut Step { sgd: self, grads: &mut grads, lr, index: 0 })
    }

    /// The velocities (empty where a parameter has had no step yet).
    pub fn velocities(&self) -> Vec<Vec<f32>> {
        self.velocity.iter().map(|v| v.as_ref().map_or_else(Vec::new, |t| floats(t.clone()))).collect()
    }

    pub fn set_velocities(&mut self, v: &[Vec<f32>], device: &<B::InnerBackend as Backend>::Device) {
        self.velocity = v
            .iter()
            .map(|d| (!d.is_empty()).then(|| Tensor::from_data(TensorData::new(d.clone(), [d.len()]), device)))
            .collect();
    }
}

fn floats<B: Backend, const D: usize>(t: Tensor<B, D>) -> Vec<f32> {
    t.into_data().convert::<f32>().to_vec::<f32>().expect("f32 data")
}

struct Collect(Vec<(Vec<usize>, Vec<f32>)>);

impl<B: Backend> ModuleVisitor<B> for Collect {
    fn visit_float<const D: usize>(&mut self, _id: ParamId, tensor: &Tensor<B, D>) {
        self.0.push((tensor.dims().to_vec(), floats(tensor.clone())));
    }
}

/// Every float parameter of `module` in visiting order: (shape, values).
pub fn parameters<B: Backend, M: Module<B>>(module: &M) -> Vec<(Vec<usize>, Vec<f32>)> {
    let mut c = Collect(Vec::new());
    module.visit(&mut c);
    c.0
}

struct Replace<'a> {
    values: &'a [(Vec<usize>, Vec<f32>)],
    index: usize,
    error: Option<String>,
}

impl<B: Backend> ModuleMapper<B> for Replace<'_> {
    fn map_float<const D: usize>(&mut self, _id: ParamId, tensor: Tensor<B, D>) -> Tensor<B, D> {
        let i = self.index;
        self.index += 1;
        match self.values.get(i) {
            Some((shape, data)) if shape[..] == tensor.dims()[..] => {
                let t = Tensor::from_data(TensorData::new(data.clone(), tensor.dims()), &tensor.device());
                if tensor.is_require_grad() {
                    t.require_grad()
                } else {
                    t
                }
            }
            other => {
                self.error.get_or_insert_with(|| {
                    format!("parameter {i}: {:?} in the file, {:?} in the network", other.map(|o| &o.0), tensor.dims())
                });
                tensor
            }
        }
    }
}

/// `module` with its float parameters replaced, in order, by `values`; an error names the first
/// that does not fit.
pub fn load_parameters<B: Backend, M: Module<B>>(module: M, values: &[(Vec<usize>, Vec<f32>)]) -> Result<M, String> {
    let mut r = Replace { values, index: 0, error: None };
    let m = module.map(&mut r);
    match r.error {
        Some(e) => Err(e),
        None if r.index != values.len() => {
            Err(format!("{} parameters in the file, {} in the network", values.len(), r.index))
        }
        None => Ok(m),
    }
}

//! §3.1's ImageNet training, resumable: SGD with momentum 0.08 (Torch7's `optim.sgd`, which
//! the paper used: dampening defaults to the momentum), NLL loss of log-softmax outputs,
//! batches of 64 augmented 119×119 patches, the learning rate of [`crate::schedule`]. Each
//! iteration passes over the 4 augmented subsets; after each, a checkpoint (model, momentum,
//! progress) replaces the previous one atomically, the conv layers are exported in the
//! classifier's weight format, and a validation folder (if given) is scored top-1/top-5.
//! Every random draw is keyed by (seed, iteration, subset, image), so a resumed run is the
//! uninterrupted one.

use crate::augment::Augment;
use crate::burn_net::{patches, PaperNet};
use crate::dataset::ImageFolder;
use crate::rng::Rng;
use crate::schedule::{learning_rate, MOMENTUM, SUBSETS};
use crate::sgd::{load_parameters, parameters, MomentumSgd};
use burn::module::AutodiffModule;
use burn::optim::GradientsParams;
use burn::tensor::activation::log_softmax;
use burn::tensor::backend::{AutodiffBackend, Backend};
use burn::tensor::{ElementConversion, Int, Tensor, TensorData};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Iterations to reach (a resumed run continues up to this many).
    pub iterations: usize,
    pub batch: usize,
    pub seed: u64,
    /// Images the mean RGB is computed on (§3.1.1: the first 10 000 shuffled).
    pub mean_images: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { iterations: 30, batch: crate::schedule::BATCH, seed: 1, mean_images: 10_000 }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct IterationStats {
    pub iteration: usize,
    pub learning_rate: f64,
    pub loss: f64,
    /// Top-1 on the augmented training batches.
    pub train_top1: f64,
    pub images: usize,
    pub skipped: usize,
    pub val_top1: Option<f64>,
    pub val_top5: Option<f64>,
    pub seconds: f64,
}

/// What a checkpoint records besides the model and the optimiser's momentum.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Progress {
    pub classes: Vec<String>,
    pub mean_rgb: [f32; 3],
    pub seed: u64,
    pub batch: usize,
    /// Iterations completed.
    pub done: usize,
    pub history: Vec<IterationStats>,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("checkpoint {0}: {1}")]
    Checkpoint(String, String),
    #[error("{0}")]
    Mismatch(String),
    #[error("training diverged: loss {loss} at iteration {iteration}, subset {subset} (learning rate {lr})")]
    Diverged { loss: f64, iteration: usize, subset: usize, lr: f64 },
    #[error(transparent)]
    Export(#[from] terrain_features::weights::WeightsError),
}

pub const CHECKPOINT: &str = "checkpoint";
/// The exported feature extractor, rewritten after every iteration.
pub const EXPORTED: &str = "paper.safetensors";

fn io(p: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::Io(p.display().to_string(), e)
}

/// The checkpoint directory to resume from, if any: `checkpoint/`, or the previous one if a
/// crash came between the two renames that replace it.
fn existing_checkpoint(out: &Path) -> Option<PathBuf> {
    [out.join(CHECKPOINT), out.join(format!(".{CHECKPOINT}.old"))]
        .into_iter()
        .find(|d| d.join("progress.json").is_file())
}

fn save_checkpoint<B: AutodiffBackend>(
    out: &Path,
    model: &PaperNet<B>,
    sgd: &MomentumSgd<B>,
    progress: &Progress,
) -> Result<(), TrainError> {
    let tmp = out.join(format!(".{CHECKPOINT}.tmp"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    // Parameters and velocities in the network's visiting order, as safetensors.
    let mut t = std::collections::BTreeMap::new();
    for (i, (shape, data)) in parameters(model).into_iter().enumerate() {
        t.insert(format!("param.{i:03}"), terrain_features::weights::Tensor { shape, data });
    }
    for (i, v) in sgd.velocities().into_iter().enumerate().filter(|(_, v)| !v.is_empty()) {
        t.insert(format!("velocity.{i:03}"), terrain_features::weights::Tensor { shape: vec![v.len()], data: v });
    }
    terrain_features::weights::save(&tmp.join("state.safetensors"), &t, &Default::default())?;
    std::fs::write(tmp.join("progress.json"), serde_json::to_vec_pretty(progress).unwrap()).map_err(io(&tmp))?;
    let (dst, old) = (out.join(CHECKPOINT), out.join(format!(".{CHECKPOINT}.old")));
    let _ = std::fs::remove_dir_all(&old);
    if dst.exists() {
        std::fs::rename(&dst, &old).map_err(io(&dst))?;
    }
    std::fs::rename(&tmp, &dst).map_err(io(&dst))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

fn load_checkpoint<B: AutodiffBackend>(
    dir: &Path,
    classes: usize,
    device: &B::Device,
) -> Result<(PaperNet<B>, MomentumSgd<B>, Progress), TrainError> {
    let ck = |e: String| TrainError::Checkpoint(dir.display().to_string(), e);
    let progress: Progress = serde_json::from_slice(&std::fs::read(dir.join("progress.json")).map_err(io(dir))?)
        .map_err(|e| ck(e.to_string()))?;
    let w = terrain_features::weights::load(&dir.join("state.safetensors"))?;
    let params: Vec<(Vec<usize>, Vec<f32>)> = w
        .tensors
        .iter()
        .filter(|(k, _)| k.starts_with("param."))
        .map(|(_, t)| (t.shape.clone(), t.data.clone()))
        .collect();
    let model = load_parameters(PaperNet::new(classes, device), &params).map_err(ck)?;
    let mut velocities = vec![Vec::new(); params.len()];
    for (k, t) in w.tensors.iter().filter(|(k, _)| k.starts_with("velocity.")) {
        let i: usize = k["velocity.".len()..].parse().map_err(|_| ck(format!("bad tensor name {k}")))?;
        *velocities.get_mut(i).ok_or_else(|| ck(format!("{k}: no such parameter")))? = t.data.clone();
    }
    let mut sgd = MomentumSgd::new(MOMENTUM);
    sgd.set_velocities(&velocities, device);
    Ok((model, sgd, progress))
}

/// Negative log-likelihood of the log-softmax of `logits` at `targets`, averaged.
pub fn nll<B: Backend>(logits: Tensor<B, 2>, targets: Tensor<B, 1, Int>) -> Tensor<B, 1> {
    let n = targets.dims()[0];
    log_softmax(logits, 1).gather(1, targets.reshape([n, 1])).mean().neg()
}

/// Per row, the rank of the target among the scores (0 = top-1); a non-finite score ranks last.
pub fn target_ranks(scores: &[f32], classes: usize, targets: &[usize]) -> Vec<usize> {
    targets
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let row = &scores[i * classes..(i + 1) * classes];
            if !row[t].is_finite() {
                return classes;
            }
            row.iter().filter(|&&s| s > row[t]).count()
        })
        .collect()
}

/// Top-1 and top-5 accuracy on `folder`'s centre crops.
pub fn evaluate<B: Backend>(
    model: &PaperNet<B>,
    folder: &ImageFolder,
    mean_rgb: [f32; 3],
    device: &B::Device,
) -> (f64, f64) {
    let (mut top1, mut top5, mut n) = (0usize, 0usize, 0usize);
    let classes = folder.classes.len();
    for chunk in (0..folder.items.len()).collect::<Vec<_>>().chunks(64) {
        let loaded: Vec<(Vec<f32>, usize)> = chunk
            .par_iter()
            .filter_map(|&i| folder.load(i).map(|px| (Augment::IDENTITY.apply(&px), folder.items[i].1)))
            .collect();
        if loaded.is_empty() {
            continue;
        }
        let imgs: Vec<Vec<f32>> = loaded.iter().map(|l| l.0.clone()).collect();
        let targets: Vec<usize> = loaded.iter().map(|l| l.1).collect();
        let scores =
            model.forward(patches::<B>(&imgs, mean_rgb, device)).into_data().convert::<f32>().to_vec::<f32>().unwrap();
        let ranks = target_ranks(&scores, classes, &targets);
        top1 += ranks.iter().filter(|&&r| r == 0).count();
        top5 += ranks.iter().filter(|&&r| r < 5).count();
        n += ranks.len();
    }
    (top1 as f64 / n.max(1) as f64, top5 as f64 / n.max(1) as f64)
}

/// Trains on `train` (scoring on `val` after each iteration), writing checkpoints and the
/// exported extractor into `out`; resumes from `out`'s checkpoint when there is one.
/// `progress` is told each batch (iteration, subset, images so far, loss) and each iteration.
pub fn train<B: AutodiffBackend>(
    train: &ImageFolder,
    val: Option<&ImageFolder>,
    out: &Path,
    opt: &TrainOptions,
    device: &B::Device,
    mut on_batch: impl FnMut(usize, usize, usize, f64),
    mut on_iteration: impl FnMut(&IterationStats),
) -> Result<(PaperNet<B>, Progress), TrainError> {
    std::fs::create_dir_all(out).map_err(io(out))?;
    let (mut model, mut sgd, mut progress) = match existing_checkpoint(out) {
        Some(dir) => {
            let (model, sgd, progress) = load_checkpoint::<B>(&dir, train.classes.len(), device)?;
            if progress.classes != train.classes || progress.seed != opt.seed || progress.batch != opt.batch {
                return Err(TrainError::Mismatch(format!(
                    "{}: the checkpoint was made with {} classes, seed {}, batch {}; this run has {} classes, seed {}, batch {} (use another --out to start afresh)",
                    dir.display(), progress.classes.len(), progress.seed, progress.batch, train.classes.len(), opt.seed, opt.batch
                )));
            }
            (model, sgd, progress)
        }
        None => {
            let mean_rgb = train.mean_rgb(opt.seed, opt.mean_images);
            let progress = Progress {
                classes: train.classes.clone(),
                mean_rgb,
                seed: opt.seed,
                batch: opt.batch,
                done: 0,
                history: Vec::new(),
            };
            (PaperNet::seeded(train.classes.len(), opt.seed, device), MomentumSgd::new(MOMENTUM), progress)
        }
    };
    let classes = train.classes.len();
    for it in progress.done..opt.iterations {
        let t0 = std::time::Instant::now();
        let lr = learning_rate(opt.batch, it);
        let (mut loss_sum, mut correct, mut images, mut skipped) = (0.0f64, 0usize, 0usize, 0usize);
        for subset in 0..SUBSETS {
            let order = train.shuffled(&mut Rng::keyed(opt.seed, &[it as u64, subset as u64]));
            for chunk in order.chunks(opt.batch) {
                let loaded: Vec<Option<(Vec<f32>, usize)>> = chunk
                    .par_iter()
                    .map(|&i| {
                        let aug = Augment::draw(&mut Rng::keyed(opt.seed, &[it as u64, subset as u64, i as u64]));
                        train.load(i).map(|px| (aug.apply(&px), train.items[i].1))
                    })
                    .collect();
                skipped += loaded.iter().filter(|l| l.is_none()).count();
                let (imgs, targets): (Vec<Vec<f32>>, Vec<usize>) = loaded.into_iter().flatten().unzip();
                if imgs.is_empty() {
                    continue;
                }
                let x = patches::<B>(&imgs, progress.mean_rgb, device);
                let y = Tensor::<B, 1, Int>::from_data(
                    TensorData::new(targets.iter().map(|&t| t as i64).collect::<Vec<_>>(), [targets.len()]),
                    device,
                );
                let logits = model.forward(x);
                let scores = logits.clone().detach().into_data().convert::<f32>().to_vec::<f32>().unwrap();
                let loss = nll(logits, y);
                let l = loss.clone().into_scalar().elem::<f64>();
                if !l.is_finite() {
                    return Err(TrainError::Diverged { loss: l, iteration: it, subset, lr });
                }
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = sgd.step(lr, model, grads);
                correct += target_ranks(&scores, classes, &targets).iter().filter(|&&r| r == 0).count();
                loss_sum += l * targets.len() as f64;
                images += targets.len();
                on_batch(it, subset, images, l);
            }
        }
        let (val_top1, val_top5) = match val {
            Some(v) => {
                let (a, b) = evaluate(&model.valid(), v, progress.mean_rgb, device);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        let stats = IterationStats {
            iteration: it,
            learning_rate: lr,
            loss: loss_sum / images.max(1) as f64,
            train_top1: correct as f64 / images.max(1) as f64,
            images,
            skipped,
            val_top1,
            val_top5,
            seconds: t0.elapsed().as_secs_f64(),
        };
        on_iteration(&stats);
        progress.history.push(stats);
        progress.done = it + 1;
        save_checkpoint(out, &model, &sgd, &progress)?;
        let meta = [
            ("trained_by".to_string(), "terrain_train imagenet (paper §3.1)".to_string()),
            ("train_folder".to_string(), train.root.display().to_string()),
            ("classes".to_string(), classes.to_string()),
            ("iterations".to_string(), progress.done.to_string()),
        ]
        .into_iter()
        .collect();
        crate::export::export(&model, progress.mean_rgb, crate::burn_net::PIXEL_SCALE, &out.join(EXPORTED), &meta)?;
    }
    Ok((model, progress))
}

//! `terrain_nav train-paper | distil`: the paper's ConvNet (§3.1) trained on an ImageNet-style
//! folder, or distilled from the shipped ImageNet backbone on unlabelled frames. Both write the
//! classifier's weight format (`--backbone paper --weights OUT`).

use crate::progress::Progress;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use terrain_features::backbone::{self, EfficientNetFeatures};
use terrain_train::backend::{distil_on, train_on, TrainDevice};
use terrain_train::dataset::{images_under, ImageFolder};
use terrain_train::distil::{DistilOptions, Frame};
use terrain_train::train::{TrainOptions, EXPORTED};

/// Where burn computes: `cpu` (ndarray, every core) or `gpu` (wgpu: Vulkan, Metal, DX12), and
/// that the GPU is there before a run starts.
fn check_device(device: &str) -> Result<TrainDevice> {
    let device = TrainDevice::by_name(device).map_err(anyhow::Error::msg)?;
    if device == TrainDevice::Gpu {
        let g = terrain_gpu::Gpu::new(terrain_gpu::Backends::PRIMARY).context("--device gpu")?;
        eprintln!("training on {}", g.describe());
    }
    Ok(device)
}

#[derive(Args)]
pub struct TrainPaperArgs {
    /// ImageNet-style folder: one sub-folder per class (ILSVRC-2012's train layout).
    #[arg(long)]
    train: PathBuf,
    /// A validation folder with the same class names: top-1/top-5 after each iteration.
    #[arg(long)]
    val: Option<PathBuf>,
    /// Output folder: checkpoint/ (resumed from when present) and paper.safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Iterations (each: the 4 augmented subsets, §3.1.2); the learning rate × 0.96 per iteration.
    #[arg(long, default_value_t = 30)]
    iterations: usize,
    #[arg(long, default_value_t = terrain_train::schedule::BATCH)]
    batch: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// cpu or gpu.
    #[arg(long, default_value = "gpu")]
    device: String,
}

pub fn train_paper(a: TrainPaperArgs) -> Result<()> {
    let device = check_device(&a.device)?;
    let tr = ImageFolder::open(&a.train)?;
    let val = a.val.as_ref().map(|v| ImageFolder::open_like(v, &tr)).transpose()?;
    eprintln!(
        "{} images in {} classes{}",
        tr.items.len(),
        tr.classes.len(),
        val.as_ref().map_or(String::new(), |v| format!("; validating on {}", v.items.len()))
    );
    let opt = TrainOptions { iterations: a.iterations, batch: a.batch, seed: a.seed, ..Default::default() };
    let per_iteration = (tr.items.len() * terrain_train::schedule::SUBSETS) as u64;
    let b = Progress::bar(per_iteration, "iteration");
    let mut on_batch = |it: usize, subset: usize, images: usize, loss: f64| {
        b.set_position(images as u64);
        b.set_message(format!("iteration {} subset {} loss {loss:.3}", it + 1, subset + 1));
    };
    let mut on_iteration = |s: &terrain_train::train::IterationStats| {
        let val = s
            .val_top1
            .map_or(String::new(), |t1| format!(", validation top-1 {t1:.3} top-5 {:.3}", s.val_top5.unwrap_or(0.0)));
        // Also when the bar is hidden (not a terminal: a log file, CI).
        b.println(format!(
            "iteration {}: lr {:.5}, loss {:.4}, train top-1 {:.3}{val}, {} images ({} skipped), {:.0} s",
            s.iteration + 1,
            s.learning_rate,
            s.loss,
            s.train_top1,
            s.images,
            s.skipped,
            s.seconds
        ));
        b.restart();
    };
    let progress = train_on(device, &tr, val.as_ref(), &a.out, &opt, &mut on_batch, &mut on_iteration)?;
    b.finish();
    println!(
        "{} iterations done; weights {} (use --backbone paper --weights it)",
        progress.done,
        a.out.join(EXPORTED).display()
    );
    Ok(())
}

#[derive(Args)]
pub struct DistilArgs {
    /// Folders of images to learn from (searched recursively).
    #[arg(long)]
    images: Vec<PathBuf>,
    /// A bag whose image topic to learn from too.
    #[arg(long)]
    bag: Option<PathBuf>,
    #[arg(long, default_value = "/stereo/left/image_raw")]
    topic: String,
    /// Every n-th image of the bag.
    #[arg(long, default_value_t = 4)]
    every: usize,
    /// The weights file to write.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 300)]
    steps: usize,
    #[arg(long, default_value_t = 8)]
    crops: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// cpu or gpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

pub fn run_distil(a: DistilArgs) -> Result<()> {
    let device = check_device(&a.device)?;
    let mut frames = Vec::new();
    let mut files = Vec::new();
    for d in &a.images {
        files.extend(images_under(d)?);
    }
    for f in &files {
        match image::open(f) {
            Ok(img) => {
                let img = img.to_rgb8();
                frames.push(Frame { width: img.width() as usize, height: img.height() as usize, rgb: img.into_raw() });
            }
            Err(e) => eprintln!("warning: skipping {}: {e}", f.display()),
        }
    }
    if let Some(bag) = &a.bag {
        let mut k = 0;
        for m in terrain_bag::BagReader::open(bag).with_context(|| format!("bag {}", bag.display()))? {
            let m = m?;
            if m.topic != a.topic {
                continue;
            }
            k += 1;
            if (k - 1) % a.every.max(1) == 0 {
                frames.push(
                    crate::bag_image::decode(&m.data)
                        .with_context(|| format!("bag {} topic {}", bag.display(), a.topic))?,
                );
            }
        }
    }
    eprintln!(
        "distilling on {} frames ({} files{})",
        frames.len(),
        files.len(),
        a.bag.as_ref().map_or(String::new(), |b| format!(", {}", b.display()))
    );
    let teacher = EfficientNetFeatures::load(&backbone::default_weights())?;
    let opt = DistilOptions { steps: a.steps, crops: a.crops, seed: a.seed, ..Default::default() };
    let b = Progress::bar(1, "distil");
    let mut progress = |what: &str, i: usize, n: usize, loss: f64| {
        b.set_length(n as u64);
        b.set_position(i as u64);
        b.set_message(if loss.is_nan() { what.to_string() } else { format!("{what} mse {loss:.3}") });
    };
    let report = distil_on(device, &teacher, &frames, &a.out, &opt, &mut progress)?;
    b.finish();
    println!(
        "{} frames, {} steps in {:.0} s: standardised mse {:.3} -> {:.3}; weights {}",
        report.frames,
        report.steps,
        report.seconds,
        report.first_loss,
        report.last_loss,
        a.out.display()
    );
    Ok(())
}

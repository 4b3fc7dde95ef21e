use crate::progress::Progress;
use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use terrain_sim::{simulate, SimConfig};

#[derive(Args)]
pub struct SimArgs {
    /// Output folder.
    #[arg(long, default_value = "data/generated")]
    out: PathBuf,
    /// Base name of the bag and truth folder.
    #[arg(long, default_value = "sample")]
    name: String,
    /// Scene and texture seed: the same seed always gives the same bag.
    #[arg(long, default_value_t = SimConfig::default().seed)]
    seed: u64,
    /// Length of the drive [s].
    #[arg(long, default_value_t = SimConfig::default().duration_s)]
    duration: f64,
    /// Frame rate [Hz].
    #[arg(long, default_value_t = SimConfig::default().rate_hz)]
    rate: f64,
    /// Ground tilt in odom, pitch [deg] (roll stays at the default).
    #[arg(long, default_value_t = SimConfig::default().ground_pitch_deg)]
    ground_pitch_deg: f64,
    /// Image width [px] of both cameras.
    #[arg(long, default_value_t = SimConfig::default().width)]
    width: u32,
    /// Image height [px].
    #[arg(long, default_value_t = SimConfig::default().height)]
    height: u32,
    /// Focal length [px] (square pixels; the principal point is the image centre). Scale it with
    /// the width to keep the field of view: 1050 for 1280×720 gives the sample's 62° across.
    #[arg(long, default_value_t = SimConfig::default().focal_px)]
    focal_px: f64,
    /// Stereo baseline [m].
    #[arg(long, default_value_t = SimConfig::default().baseline_m)]
    baseline_m: f64,
    /// Do nothing if <out>/<name>.bag exists and its truth was written by this simulator version.
    #[arg(long)]
    if_stale: bool,
}

pub fn run(a: SimArgs) -> anyhow::Result<()> {
    if a.if_stale
        && a.out.join(format!("{}.bag", a.name)).exists()
        && terrain_sim::truth::is_current(&a.out.join(format!("{}_truth", a.name)))
    {
        println!("{}/{}.bag is current ({})", a.out.display(), a.name, terrain_sim::GENERATOR);
        return Ok(());
    }
    let cfg = SimConfig {
        seed: a.seed,
        duration_s: a.duration,
        rate_hz: a.rate,
        ground_pitch_deg: a.ground_pitch_deg,
        width: a.width,
        height: a.height,
        focal_px: a.focal_px,
        baseline_m: a.baseline_m,
        ..SimConfig::default()
    };
    if !(16..=8192).contains(&cfg.width) || !(16..=8192).contains(&cfg.height) {
        anyhow::bail!("--width {} --height {}: each must be 16 to 8192 px", cfg.width, cfg.height);
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(cfg.focal_px) || !positive(cfg.baseline_m) {
        anyhow::bail!("--focal-px {} --baseline-m {}: both must be positive", cfg.focal_px, cfg.baseline_m);
    }
    let bar = Progress::bar(cfg.frame_count() as u64, "rendering stereo frames");
    let out = simulate(&cfg, &a.out, &a.name, |done, _| bar.set_position(done as u64))
        .with_context(|| format!("simulating into {}", a.out.display()))?;
    bar.finish();
    println!("bag:   {}", out.bag.display());
    println!("truth: {}", out.truth_dir.display());
    println!("{} frames of {}x{} stereo at {} Hz (seed {})", out.frames, cfg.width, cfg.height, cfg.rate_hz, cfg.seed);
    Ok(())
}

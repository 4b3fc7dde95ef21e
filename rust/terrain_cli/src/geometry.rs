//! `terrain_nav geometry`: the geometry yardstick on real stereo pairs
//! (`terrain_yardstick::stereo_scenes`): every matcher and plane method on every pair, as a
//! Markdown table (printed, and written with `--out`).

use anyhow::Context;
use std::path::PathBuf;
use terrain_yardstick::stereo_scenes::{self, Method};

#[derive(clap::Args)]
pub struct GeometryArgs {
    /// The repository's data folder (pcl_testdata/, stereodemo_oakd/, real_terrain/).
    #[arg(long, default_value = "data")]
    data: PathBuf,
    /// Also write the table to this Markdown file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write each pair as a bag (`<scene>.bag`: the pair repeated, camera_info, /tf with
    /// the nominal mount) into this folder, for `terrain_nav run --bag` and `replay.launch`.
    #[arg(long)]
    bags: Option<PathBuf>,
    /// Stereo frames in each bag (at 10 Hz).
    #[arg(long, default_value_t = 20)]
    frames: usize,
}

pub fn run(args: GeometryArgs) -> anyhow::Result<()> {
    let scenes =
        stereo_scenes::load(&args.data).with_context(|| format!("loading pairs under {}", args.data.display()))?;
    if let Some(dir) = &args.bags {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
        for scene in &scenes {
            let path = scene.write_bag(&dir.join(format!("{}.bag", scene.name)), args.frames, 10.0)?;
            eprintln!("wrote {} ({} frames of the real pair)", path.display(), args.frames);
        }
    }
    let methods = Method::all();
    let bar = crate::progress::Progress::bar((scenes.len() * (methods.len() + 1)) as u64, "real stereo scenes");
    let mut scores = Vec::new();
    for scene in &scenes {
        bar.set_message(format!("{}: truth plane", scene.name));
        let truth = scene.truth_plane()?;
        bar.inc(1);
        for m in &methods {
            bar.set_message(format!("{}: {}", scene.name, m.name));
            scores.push(stereo_scenes::score(scene, m, &truth)?);
            bar.inc(1);
        }
    }
    bar.finish();
    for scene in &scenes {
        let (pitch, roll, height) = scene.mount;
        println!(
            "{}: {}; nominal mount {pitch}° down, {roll}° roll, {height:.1} m up; max range {} m",
            scene.name, scene.source, scene.max_range_m
        );
    }
    println!();
    let table = stereo_scenes::table(&scores);
    println!("{table}");
    if let Some(out) = args.out {
        terrain_core::atomic::write_atomic(&out, table.as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

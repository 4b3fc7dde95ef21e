//! What a yardstick run tells people: the budget × seed table with means and spreads per
//! method, per-scene means, the CSV of every cell, and the learning curve (the paper's Fig. 5,
//! measured: more labels, better labels) as a PNG with labelled axes.

use crate::protocol::Results;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

fn pct(b: f64) -> String {
    let p = b * 100.0;
    if (p - p.round()).abs() < 1e-9 {
        format!("{p:.0} %")
    } else {
        format!("{p} %")
    }
}

fn cell(v: Option<f64>) -> String {
    v.map_or("    –".into(), |v| format!("{v:.3}"))
}

/// The tables, as printed.
pub fn table(r: &Results) -> String {
    let mut s = String::new();
    for (m, method) in r.methods.iter().enumerate() {
        let _ = writeln!(s, "{} — mIoU (drivable, obstacle), mean over {} scenes", method.name(), r.scenes.len());
        let seeds: String = r.seeds.iter().map(|k| format!("  seed {k}")).collect();
        let _ = writeln!(s, "  budget  {seeds}    mean  spread   worst  worst one scene at one seed   untaught");
        for b in 0..r.budgets.len() {
            let per_seed: String = (0..r.seeds.len()).map(|k| format!("   {}", cell(r.over_scenes(m, b, k)))).collect();
            let (mean, spread) = r
                .summary(m, b)
                .map_or(("    –".into(), "    –".into()), |(a, b)| (format!("{a:.3}"), format!("{b:.3}")));
            let worst_seed = cell(r.worst_seed(m, b));
            let worst = r
                .worst_cell(m, b)
                .map_or("–".into(), |(v, si, k)| format!("{v:.3} ({} seed {})", r.scenes[si], r.seeds[k]));
            let untaught = r.untaught_share(m, b).map_or("–".into(), |u| format!("{:.1} %", u * 100.0));
            let _ = writeln!(
                s,
                "  {:>6}{per_seed}   {mean}   {spread}   {worst_seed}  {worst:<28} {untaught:>7}",
                pct(r.budgets[b])
            );
        }
        if let Some((rho, n)) = r.self_check_correlation(m) {
            let _ = writeln!(
                s,
                "  self-check (leave one stroke out) against the scored mIoU: Pearson r = {rho:.2} over {n} cells"
            );
        }
    }
    let _ = writeln!(
        s,
        "\nper scene, mean over seeds ({}):",
        r.budgets.iter().map(|&b| pct(b)).collect::<Vec<_>>().join(" / ")
    );
    let width = r.scenes.iter().map(|n| n.len()).max().unwrap_or(5).max(5);
    for (si, name) in r.scenes.iter().enumerate() {
        let mut line = format!("  {name:<width$}");
        for m in 0..r.methods.len() {
            let vals: Vec<String> = (0..r.budgets.len()).map(|b| cell(r.scene_mean(m, si, b))).collect();
            let _ = write!(line, "   {}", vals.join(" "));
        }
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(s, "  (columns: {})", r.methods.iter().map(|m| m.name()).collect::<Vec<_>>().join(" | "));
    s
}

/// Every cell: method,scene,budget,seed,miou,untaught (share of scored pixels),self_check
/// (expected accuracy, when run).
pub fn csv(r: &Results) -> String {
    let mut s = String::from("method,scene,budget,seed,miou,untaught,self_check\n");
    for (m, method) in r.methods.iter().enumerate() {
        for (si, scene) in r.scenes.iter().enumerate() {
            for (b, budget) in r.budgets.iter().enumerate() {
                for (k, seed) in r.seeds.iter().enumerate() {
                    let v = r.get(m, si, b, k).map_or(String::new(), |v| format!("{v:.5}"));
                    let u = r.untaught_at(m, si, b, k).map_or(String::new(), |v| format!("{v:.5}"));
                    let c = r.self_check_at(m, si, b, k).map_or(String::new(), |v| format!("{v:.5}"));
                    let _ = writeln!(s, "{},{scene},{budget},{seed},{v},{u},{c}", method.name());
                }
            }
        }
    }
    s
}

/// The font the plot is lettered in: `$TERRAIN_NAV_FONT`, else Debian's DejaVu Sans
/// (`fonts-dejavu-core`, installed by scripts/setup.sh).
fn register_font() -> Result<(), String> {
    use std::sync::OnceLock;
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let path = std::env::var("TERRAIN_NAV_FONT")
            .unwrap_or_else(|_| "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf".into());
        let bytes = std::fs::read(&path).map_err(|e| {
            format!("the plot's font {path}: {e} (install fonts-dejavu-core, or set TERRAIN_NAV_FONT to a .ttf)")
        })?;
        plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(bytes.into_boxed_slice()))
            .map_err(|_| format!("{path} is not a font plotters can read"))
    })
    .clone()
}

/// A line of a plot: its name and points (x, y, low, high; low = high = y: no bar).
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// Lines with spread bars over x (log scale when `log_x`) and y in 0..1, lettered; written
/// atomically as PNG.
pub fn plot_lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
    log_x: bool,
) -> Result<(), String> {
    register_font()?;
    let (w, h) = (900u32, 560u32);
    let mut pixels = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let (lo, hi) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        let (lo, hi) = if lo > hi {
            (1.0, 2.0)
        } else if lo == hi {
            (lo * 0.5, hi * 2.0)
        } else {
            (lo, hi)
        };
        let colours = [RGBColor(30, 90, 200), RGBColor(200, 40, 40), RGBColor(40, 150, 60), RGBColor(120, 60, 160)];
        let mut builder = ChartBuilder::on(&root);
        builder.caption(title, ("sans-serif", 22)).margin(16).x_label_area_size(48).y_label_area_size(64);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(x_desc)
                    .y_desc(y_desc)
                    .x_labels(8)
                    .y_labels(11)
                    .label_style(("sans-serif", 15))
                    .axis_desc_style(("sans-serif", 17))
                    .draw()
                    .map_err(|e| e.to_string())?;
                for (i, s) in series.iter().enumerate() {
                    let c = colours[i % colours.len()];
                    chart
                        .draw_series(LineSeries::new(s.points.iter().map(|p| (p.0, p.1)), c.stroke_width(2)))
                        .map_err(|e| e.to_string())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
                    chart
                        .draw_series(s.points.iter().map(|p| Circle::new((p.0, p.1), 4, c.filled())))
                        .map_err(|e| e.to_string())?;
                    chart
                        .draw_series(
                            s.points
                                .iter()
                                .filter(|p| p.3 > p.2)
                                .map(|p| PathElement::new(vec![(p.0, p.2), (p.0, p.3)], c.stroke_width(2))),
                        )
                        .map_err(|e| e.to_string())?;
                }
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerRight)
                    .background_style(WHITE.mix(0.9))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 15))
                    .draw()
                    .map_err(|e| e.to_string())?;
            }};
        }
        if log_x {
            draw!(builder
                .build_cartesian_2d((lo / 1.3..hi * 1.3).log_scale(), 0.0..1.0f64)
                .map_err(|e| e.to_string())?);
        } else {
            let pad = (hi - lo) * 0.05;
            draw!(builder.build_cartesian_2d(lo - pad..hi + pad, 0.0..1.0f64).map_err(|e| e.to_string())?);
        }
        root.present().map_err(|e| e.to_string())?;
    }
    let img = image::RgbImage::from_raw(w, h, pixels).expect("the plot's size");
    terrain_core::atomic::save_png_atomic(&img, path).map_err(|e| e.to_string())
}

/// The learning curve: per method, mean mIoU over scenes against the share of the frame
/// stroked (log scale), with each budget's spread over seeds as a bar.
pub fn plot(r: &Results, path: &Path, title: &str) -> Result<(), String> {
    let series: Vec<Series> = r
        .methods
        .iter()
        .enumerate()
        .map(|(m, method)| Series {
            name: method.name(),
            points: (0..r.budgets.len())
                .filter_map(|b| {
                    let seeds: Vec<f64> = (0..r.seeds.len()).filter_map(|k| r.over_scenes(m, b, k)).collect();
                    let (mean, _) = r.summary(m, b)?;
                    Some((
                        r.budgets[b] * 100.0,
                        mean,
                        seeds.iter().cloned().fold(f64::MAX, f64::min),
                        seeds.iter().cloned().fold(f64::MIN, f64::max),
                    ))
                })
                .collect(),
        })
        .collect();
    plot_lines(
        path,
        title,
        "labelled share of the stroked frame [%] (log scale)",
        "mIoU of drivable and obstacle, mean over scenes",
        &series,
        true,
    )
}

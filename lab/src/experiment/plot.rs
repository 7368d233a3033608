//! PNG plots like the paper's figures: reference and actual paths (Figs. 4, 8, 9), distance error
//! of every run on one chart (Figs. 5, 10), and theta^ over time (Figs. 6, 7).
//!
//! Text is drawn with the DejaVu Sans font kept in the repository (`assets/fonts`) through
//! plotters' ab_glyph backend, so plotting needs no system font library.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;
use shared_types::config::Scenario;

use super::output::OutputError;
use super::{RunResult, Sample};

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// At most this many points per drawn series (long runs are decimated for drawing only).
const MAX_POINTS: usize = 4000;

fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; failing to parse it is a build defect, reported at draw time.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn decimated(samples: &[Sample]) -> impl Iterator<Item = &Sample> {
    let stride = samples.len().div_ceil(MAX_POINTS).max(1);
    samples.iter().step_by(stride)
}

fn plot_err(path: PathBuf) -> impl Fn(String) -> OutputError {
    move |message| OutputError::Plot { path: path.clone(), message }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// Writes every plot of `results` into `dir` and returns the files.
pub fn write_all(dir: &Path, scenario: &Scenario, results: &[RunResult]) -> Result<Vec<PathBuf>, OutputError> {
    register_font();
    let mut files = vec![];
    for r in results {
        files.push(paths(dir, scenario, r)?);
        files.push(theta(dir, scenario, r)?);
    }
    files.push(distance_error(dir, scenario, results)?);
    if let Some(f) = laws(dir, scenario, results)? {
        files.push(f);
    }
    Ok(files)
}

/// The series legend, drawn the same way on every chart (linear or log axes).
fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<(), String> {
    legend_sized(chart, 15)
}

/// [`legend`] with labels of `font` pixels (small multiples use smaller ones).
fn legend_sized<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    font: u32,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", font))
        .draw()
        .map_err(|x| x.to_string())
}

fn paths(dir: &Path, scenario: &Scenario, r: &RunResult) -> Result<PathBuf, OutputError> {
    let path = dir.join(format!("{}_path.png", r.name));
    super::output::create_parent(&path)?;
    let e = plot_err(path.clone());
    let pts: Vec<&Sample> = decimated(&r.samples).collect();
    let (x0, x1) = range(pts.iter().flat_map(|s| [s.x, s.x_d]));
    let (y0, y1) = range(pts.iter().flat_map(|s| [s.y, s.y_d]));
    // equal scale on both axes
    let span = (x1 - x0).max(y1 - y0) / 2.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let root = BitMapBackend::new(&path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: {} - reference and actual paths", scenario.name, r.name), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(cx - span..cx + span, cy - span..cy + span)
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    chart
        .draw_series(LineSeries::new(pts.iter().map(|s| (s.x_d, s.y_d)), BLACK.stroke_width(1)))
        .map_err(|x| e(x.to_string()))?
        .label("reference h_d")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(LineSeries::new(pts.iter().map(|s| (s.x, s.y)), PALETTE[0].stroke_width(2)))
        .map_err(|x| e(x.to_string()))?
        .label("robot h")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[0].stroke_width(2)));
    legend(&mut chart).map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(path.clone())
}

/// The robustness benchmark's runs, `<plant>/<law>`, as (plants, laws) in their first order;
/// None when any run is named otherwise.
fn plants_and_laws(results: &[RunResult]) -> Option<(Vec<&str>, Vec<&str>)> {
    let (mut plants, mut laws) = (vec![], vec![]);
    for r in results {
        let (p, l) = r.name.split_once('/')?;
        if !plants.contains(&p) {
            plants.push(p);
        }
        if !laws.contains(&l) {
            laws.push(l);
        }
    }
    (!plants.is_empty()).then_some((plants, laws))
}

fn distance_error(dir: &Path, scenario: &Scenario, results: &[RunResult]) -> Result<PathBuf, OutputError> {
    match plants_and_laws(results) {
        Some((plants, laws)) if plants.len() > 1 => distance_error_panels(dir, scenario, results, &plants, &laws),
        _ => distance_error_one(dir, scenario, results),
    }
}

/// Small multiples: one panel per robot (plant), the laws in each, each law in the same colour
/// in every panel.
fn distance_error_panels(
    dir: &Path,
    scenario: &Scenario,
    results: &[RunResult],
    plants: &[&str],
    laws: &[&str],
) -> Result<PathBuf, OutputError> {
    let path = dir.join("distance_error.png");
    let e = plot_err(path.clone());
    let cols = plants.len().min(3);
    let rows = plants.len().div_ceil(cols);
    let root = BitMapBackend::new(&path, (cols as u32 * 520, rows as u32 * 340 + 50)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let root = root
        .titled(&format!("{}: distance error ||h_d - h||, one panel per robot", scenario.name), ("sans-serif", 22))
        .map_err(|x| e(x.to_string()))?;
    let panels = root.split_evenly((rows, cols));
    for (area, plant) in panels.iter().zip(plants) {
        let mine: Vec<(usize, &RunResult)> = results
            .iter()
            .filter_map(|r| {
                let (p, l) = r.name.split_once('/')?;
                (p == *plant).then(|| (laws.iter().position(|x| *x == l).unwrap_or(0), r))
            })
            .collect();
        let (_, y1) = range(mine.iter().flat_map(|(_, r)| decimated(&r.samples).map(|s| s.dist_error)));
        let mut chart = ChartBuilder::on(area)
            .caption(*plant, ("sans-serif", 17))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..scenario.duration_s, 0.0..y1)
            .map_err(|x| e(x.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("error [m]")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        for (k, r) in mine {
            let c = PALETTE[k % PALETTE.len()];
            let law = laws[k].to_string();
            chart
                .draw_series(LineSeries::new(decimated(&r.samples).map(|s| (s.t, s.dist_error)), c.stroke_width(2)))
                .map_err(|x| e(x.to_string()))?
                .label(law)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        legend_sized(&mut chart, 12).map_err(|x| e(x.to_string()))?;
    }
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(path.clone())
}

fn distance_error_one(dir: &Path, scenario: &Scenario, results: &[RunResult]) -> Result<PathBuf, OutputError> {
    let path = dir.join("distance_error.png");
    let e = plot_err(path.clone());
    let (_, y1) = range(results.iter().flat_map(|r| decimated(&r.samples).map(|s| s.dist_error)));
    let root = BitMapBackend::new(&path, (1100, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: distance error ||h_d - h||", scenario.name), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..scenario.duration_s, 0.0..y1)
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("distance error [m]")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    for (i, r) in results.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(decimated(&r.samples).map(|s| (s.t, s.dist_error)), c.stroke_width(2)))
            .map_err(|x| e(x.to_string()))?
            .label(r.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart).map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(path.clone())
}

/// For runs named `<plant>/<law>` (the robustness benchmark): the last window's mean distance
/// error of every law on every plant, one row per plant (its name at the left, where names of
/// any length do not overlap), one marker colour per law, on a log scale: `laws.png`.
fn laws(dir: &Path, scenario: &Scenario, results: &[RunResult]) -> Result<Option<PathBuf>, OutputError> {
    let Some((plants, law_names)) = plants_and_laws(results) else { return Ok(None) };
    let split: Vec<(&str, &str, f64)> = results
        .iter()
        .filter_map(|r| {
            let (plant, law) = r.name.split_once('/')?;
            Some((plant, law, r.metrics.windows().last()?.mean_dist_error_m))
        })
        .collect();
    if split.len() != results.len() {
        return Ok(None);
    }
    let path = dir.join("laws.png");
    let e = plot_err(path.clone());
    let (lo, hi) = split.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), s| (lo.min(s.2), hi.max(s.2)));
    let longest = plants.iter().map(|p| p.len()).max().unwrap_or(8) as u32;
    let height = 140 + 55 * plants.len() as u32;
    let root = BitMapBackend::new(&path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let last = scenario.windows.last().map_or(String::new(), |w| format!(" ({:.0}-{:.0} s)", w.from_s, w.to_s));
    // the first plant at the top
    let n = plants.len() as f64;
    let row = |k: usize| n - 1.0 - k as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: mean distance error after adaptation{last}", scenario.name), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(20 + 8 * longest)
        // room at the right for the legend, clear of the markers
        .build_cartesian_2d(((lo * 0.7).max(1e-5)..hi * 6.0).log_scale(), -0.5..n - 0.5)
        .map_err(|x| e(x.to_string()))?;
    let names = plants.clone();
    chart
        .configure_mesh()
        .y_labels(plants.len())
        .y_label_formatter(&|y| {
            let k = (n - 1.0 - y).round();
            if (y - y.round()).abs() < 1e-6 && k >= 0.0 {
                names.get(k as usize).map_or(String::new(), |s| s.to_string())
            } else {
                String::new()
            }
        })
        // labels at 1, 2 and 5 of each decade only: the log axis' other ticks would run together
        .x_label_formatter(&|x| {
            let m = x / 10f64.powf(x.log10().floor());
            let label = [1.0, 2.0, 5.0].iter().any(|k| (m - k).abs() < 0.02 * k);
            if label {
                format!("{x}")
            } else {
                String::new()
            }
        })
        .x_desc("distance error [m], log scale")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(x.to_string()))?;
    for (i, law) in law_names.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        // the laws of a row side by side a little, so equal values stay visible
        let dy = (i as f64 - (law_names.len() as f64 - 1.0) / 2.0) * 0.12;
        let pts: Vec<(f64, f64)> = plants
            .iter()
            .enumerate()
            .filter_map(|(k, p)| split.iter().find(|s| s.0 == *p && s.1 == *law).map(|s| (s.2, row(k) + dy)))
            .collect();
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 6, c.filled())))
            .map_err(|x| e(x.to_string()))?
            .label(law.to_string())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    legend(&mut chart).map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(Some(path.clone()))
}

const THETA_UNITS: [&str; 6] = ["s", "s", "s m/rad^2", "-", "s/m", "-"];

fn theta(dir: &Path, scenario: &Scenario, r: &RunResult) -> Result<PathBuf, OutputError> {
    let path = dir.join(format!("{}_theta.png", r.name));
    super::output::create_parent(&path)?;
    let e = plot_err(path.clone());
    let root = BitMapBackend::new(&path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let root = root
        .titled(
            &format!("{}: {} - parameter estimates theta^ (dashed: plant's true value)", scenario.name, r.name),
            ("sans-serif", 22),
        )
        .map_err(|x| e(x.to_string()))?;
    let panels = root.split_evenly((3, 2));
    let end = scenario.duration_s;
    for (i, area) in panels.iter().enumerate() {
        let truth = r.theta_true_final[i];
        let (y0, y1) = range(decimated(&r.samples).map(|s| s.theta_hat[i]).chain([truth]));
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(75)
            .build_cartesian_2d(0.0..end, y0..y1)
            .map_err(|x| e(x.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(format!("theta^_{} [{}]", i + 1, THETA_UNITS[i]))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        let c = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(decimated(&r.samples).map(|s| (s.t, s.theta_hat[i])), c.stroke_width(2)))
            .map_err(|x| e(x.to_string()))?;
        chart
            .draw_series(DashedLineSeries::new([(0.0, truth), (end, truth)], 6, 4, BLACK.into()))
            .map_err(|x| e(x.to_string()))?;
    }
    root.present().map_err(|x| e(x.to_string()))?;
    Ok(path.clone())
}

//! PNG plots with plotters' bitmap backend: training loss curves, error vs horizon, and true vs
//! predicted hand trajectories.
//!
//! Text is rendered with plotters' `ab_glyph` backend, which needs no fontconfig: it is given a
//! TrueType file read at run time — `$INTENTMOTION_FONT`, else the first of a few common
//! locations of DejaVu Sans / Liberation Sans. Without any, the plots are drawn without text
//! (axes, tick marks and curves only; the colours are listed in the markdown report).

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::eval::FoldReport;
use crate::train::History;

/// Where a sans-serif TrueType font is commonly installed.
const FONT_CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Curve colours, in order: model (true intention), model (classifier), zero-, constant-velocity.
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(120, 120, 120),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];

/// Whether a font was found and registered (once per process).
fn text_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let from_env = std::env::var_os("INTENTMOTION_FONT").map(std::path::PathBuf::from);
        let paths = from_env.into_iter().chain(FONT_CANDIDATES.iter().map(std::path::PathBuf::from));
        paths.filter_map(|p| std::fs::read(p).ok()).any(|bytes| {
            // plotters keeps fonts for the whole process; leaking the one file read is the intent.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        })
    })
}

/// A plot failure, with the file.
fn plot_error(path: &Path, e: impl std::fmt::Display) -> String {
    format!("cannot draw {}: {e}", path.display())
}

/// Draws one line chart of `series` (name, points).
fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), String> {
    let text = text_available();
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let points = series.iter().flat_map(|(_, p)| p.iter());
    let (x_max, y_min, y_max) = points
        .filter(|(_, y)| y.is_finite())
        .fold((1.0f64, 0.0f64, 0.0f64), |(x, lo, hi), &(px, py)| (x.max(px), lo.min(py), hi.max(py)));
    let pad = ((y_max - y_min) * 0.05).max(1e-6);
    let (y_min, y_max) = (if y_min < 0.0 { y_min - pad } else { 0.0 }, y_max + pad);
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20).x_label_area_size(if text { 40 } else { 10 }).y_label_area_size(if text { 70 } else { 10 });
    if text {
        builder.caption(title, ("sans-serif", 24));
    }
    let mut chart = builder.build_cartesian_2d(0.0..x_max, y_min..y_max).map_err(|e| plot_error(path, e))?;
    configure_mesh(&mut chart, text, x_label, y_label, path)?;
    for (k, (name, pts)) in series.iter().enumerate() {
        let finite = pts.iter().copied().filter(|(_, y)| y.is_finite());
        named_line(&mut chart, name, finite, COLOURS[k % COLOURS.len()], text, path)?;
    }
    legend(&mut chart, text, 16, path)?;
    root.present().map_err(|e| plot_error(path, e))
}

/// `points` as a line of `colour`, named `name` in the chart's legend (when there is text).
fn named_line(
    chart: &mut Chart<'_, '_>,
    name: &str,
    points: impl IntoIterator<Item = (f64, f64)>,
    colour: RGBColor,
    text: bool,
    path: &Path,
) -> Result<(), String> {
    let drawn = chart.draw_series(LineSeries::new(points, colour.stroke_width(2))).map_err(|e| plot_error(path, e))?;
    if text {
        drawn.label(name).legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    Ok(())
}

/// The legend of the chart's named lines, in `font_size` points (nothing without text).
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, text: bool, font_size: u32, path: &Path) -> Result<(), String> {
    if !text {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(|e| plot_error(path, e))
}

/// A chart with f64 axes.
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn configure_mesh(
    chart: &mut Chart<'_, '_>,
    text: bool,
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> Result<(), String> {
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 14));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| plot_error(path, e))
}

/// Training loss curves (total, and each term for a single run) as log10 of the loss, smoothed
/// over 25 iterations.
pub fn losses(path: &Path, runs: &[(String, &History)]) -> Result<(), String> {
    let smooth = |v: &[f32]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .map(|(i, _)| {
                let window = &v[i.saturating_sub(24)..=i];
                (i as f64, (window.iter().map(|&x| f64::from(x)).sum::<f64>() / window.len() as f64).log10())
            })
            .collect()
    };
    let mut series = Vec::new();
    for (name, h) in runs {
        series.push((format!("{name}: total"), smooth(&h.total)));
        if runs.len() == 1 {
            for (k, term) in h.terms.iter().enumerate() {
                let column: Vec<f32> = h.values.iter().map(|row| row.get(k).copied().unwrap_or(f32::NAN)).collect();
                series.push((format!("{name}: L_{term}"), smooth(&column)));
            }
        }
    }
    line_chart(path, "training loss", "iteration", "log10 loss (25-iteration mean)", &series)
}

/// Mean joint error per rollout frame, one curve per model / baseline.
pub fn horizon(path: &Path, curves: &[(String, Vec<f64>)]) -> Result<(), String> {
    let series: Vec<(String, Vec<(f64, f64)>)> = curves
        .iter()
        .map(|(name, v)| (name.clone(), v.iter().enumerate().map(|(t, &e)| ((t + 1) as f64, e)).collect()))
        .collect();
    line_chart(path, "error vs horizon (25-frame rollout)", "predicted frame (30 Hz)", "mean joint error (m)", &series)
}

/// The hand's path (x–y, metres) in a few windows: observed, true and predicted, named in each
/// panel's legend; one panel per window, first fold with trajectories.
pub fn trajectories(path: &Path, folds: &[FoldReport]) -> Result<(), String> {
    let text = text_available();
    let Some(fold) = folds.iter().find(|f| !f.trajectories.is_empty()) else { return Ok(()) };
    let root = BitMapBackend::new(path, (1000, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_error(path, e))?;
    let cols = fold.trajectories.len().clamp(1, 2);
    let rows = fold.trajectories.len().div_ceil(cols);
    for (panel, t) in root.split_evenly((rows, cols)).iter().zip(&fold.trajectories) {
        let all = t.observed.iter().chain(&t.truth).chain(&t.predicted);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in all {
            for a in 0..2 {
                lo[a] = lo[a].min(f64::from(p[a]));
                hi[a] = hi[a].max(f64::from(p[a]));
            }
        }
        // Equal scales on both axes, with a margin.
        let half = ((hi[0] - lo[0]).max(hi[1] - lo[1]) / 2.0).max(0.05) * 1.1;
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let mut builder = ChartBuilder::on(panel);
        builder.margin(15).x_label_area_size(if text { 30 } else { 5 }).y_label_area_size(if text { 50 } else { 5 });
        if text {
            builder.caption(format!("{}, window from frame {}", t.trial, t.start), ("sans-serif", 16));
        }
        let mut chart = builder
            .build_cartesian_2d(centre[0] - half..centre[0] + half, centre[1] - half..centre[1] + half)
            .map_err(|e| plot_error(path, e))?;
        configure_mesh(&mut chart, text, "x (m)", "y (m)", path)?;
        let xy = |v: &[[f32; 3]]| v.iter().map(|p| (f64::from(p[0]), f64::from(p[1]))).collect::<Vec<_>>();
        let lines = [
            ("observed (50 frames)", xy(&t.observed), COLOURS[2]),
            ("true (25 frames)", xy(&t.truth), COLOURS[3]),
            ("predicted (25 frames)", xy(&t.predicted), COLOURS[4]),
        ];
        for (name, points, colour) in lines {
            named_line(&mut chart, name, points.iter().copied(), colour, text, path)?;
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 2, colour.filled())))
                .map_err(|e| plot_error(path, e))?;
        }
        legend(&mut chart, text, 12, path)?;
    }
    root.present().map_err(|e| plot_error(path, e))
}

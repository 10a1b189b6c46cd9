//! `trainer plot`: PNG training curves like the paper's figures, drawn from one or more run
//! directories' `metrics.jsonl`.
//!
//! This module owns the windowed statistics ([`moving_band`]), finding a font for the text
//! at run time (plotters' `ab_glyph` backend ships none), and the figures themselves (the
//! metrics file is read by [`crate::metrics`]):
//!
//! | file | what | window |
//! | --- | --- | --- |
//! | `env_reward.png` | environment reward (the paper's Figure "training over 100k games") | `window` |
//! | `total_reward.png` | total reward R (Eq. 1) | `window` |
//! | `intermediate_reward.png` | intermediate reward T (tracking module) | `window` |
//! | `game_length.png` | game length in steps | `length_window` |
//! | `win_rate.png` | fraction of games won | `window` |
//! | `exploration_reward.png` | exploration reward (new cells) | `window` |
//! | `losses.png` | policy loss, value loss, entropy, approx. KL per update | none |
//!
//! The x axis is the game index of the RL phase (warm-up included), each run is one colored
//! line (the trailing moving mean, starting once its window holds a tenth of the window's
//! games) with a shaded 95% band (see [`moving_band`] for which band and why), the legend at
//! the right names the run directories, and dashed vertical lines mark the first run's phase
//! boundaries (where the `phase` field of its game lines changes), labelled with the phase
//! names. Update statistics are drawn as they are, one point per update.

use crate::metrics::{self, Game, Run, Update};
use anyhow::{bail, Context};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The image size `trainer plot` draws (width, height in pixels).
pub const DEFAULT_SIZE: (u32, u32) = (1200, 700);

/// The environment variable naming a TrueType/OpenType font file for the plots' text.
pub const FONT_ENV: &str = "POMMER_PLOT_FONT";

/// Fonts tried, in order, when [`FONT_ENV`] is not set; then any `.ttf` under [`FONT_ROOT`].
const FONT_CANDIDATES: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/liberation2/LiberationSans-Regular.ttf",
];

/// Searched for any `.ttf` file when no candidate exists.
const FONT_ROOT: &str = "/usr/share/fonts";

/// Line colors, one per run (Tableau 10), reused in turn past ten runs.
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// What [`plot`] draws and where.
#[derive(Clone, Debug)]
pub struct PlotOptions {
    /// The folder the PNG files are written to (created if missing).
    pub out: PathBuf,
    /// Moving-average window in games for the rewards and the win rate (the paper: 2,000).
    pub window: usize,
    /// Moving-average window in games for the game length (the paper: 5,000).
    pub length_window: usize,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
}

/// The moving mean of a trailing window and the half-width of its 95% band.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Mean of the values in the window.
    pub mean: f64,
    /// The band is `mean ± half_width`.
    pub half_width: f64,
}

/// Moving mean and 95% band over a trailing window of `window` values, for every position.
///
/// At position `i` the window holds values `max(0, i + 1 - window) ..= i` (so the first
/// `window - 1` positions average the `i + 1` values seen so far). The band is the 95%
/// confidence interval of the window's mean, `mean ± 1.96 · s / √n`, with `s` the sample
/// standard deviation (n − 1) of the `n` values in the window (0 when `n = 1`).
///
/// Why the interval of the mean and not the spread of single games (`mean ± 1.96 · s`): the
/// paper says only "95% variance bounds within the moving window", without a formula. Its
/// figures compare six agents' curves on one axis; single-game rewards are −1, 0 or +1, so a
/// ±1.96·s band would cover most of the axis for every run and the curves could not be told
/// apart, while the interval of the mean shows what the comparison needs: whether two moving
/// averages differ by more than their noise.
///
/// O(n): running sums of the values and their squares, both taken relative to the first
/// value so that large offsets (game lengths in the hundreds) lose no precision.
///
/// # Panics
/// If `window` is 0.
pub fn moving_band(values: &[f64], window: usize) -> Vec<Band> {
    assert!(window > 0, "moving_band: window must be at least 1");
    let shift = values.first().copied().unwrap_or(0.0);
    let (mut sum, mut sum_sq) = (0.0f64, 0.0f64);
    let mut out = Vec::with_capacity(values.len());
    for (i, &v) in values.iter().enumerate() {
        let d = v - shift;
        sum += d;
        sum_sq += d * d;
        if i >= window {
            let old = values[i - window] - shift;
            sum -= old;
            sum_sq -= old * old;
        }
        let n = (i + 1).min(window) as f64;
        let mean = sum / n;
        let half_width = if n > 1.0 {
            let variance = ((sum_sq - sum * mean) / (n - 1.0)).max(0.0);
            1.96 * (variance / n).sqrt()
        } else {
            0.0
        };
        out.push(Band {
            mean: shift + mean,
            half_width,
        });
    }
    out
}

/// Draws every figure of the module doc for the runs in `run_dirs` (the first run's phase
/// boundaries are marked) into `options.out`; returns the files written.
///
/// Every run is read before anything is drawn, so a bad metrics file fails before any PNG is
/// written; a run without game lines is an error.
pub fn plot(run_dirs: &[PathBuf], options: &PlotOptions) -> anyhow::Result<Vec<PathBuf>> {
    let runs = read_runs(run_dirs, options)?;
    register_font()?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;

    let max_points = 2 * options.size.0 as usize;
    let phases = runs[0].phase_starts();
    let mut written = Vec::new();
    for figure in band_figures(options) {
        let curves: Vec<Curve> = runs.iter().map(|r| curve(r, &figure, max_points)).collect();
        let path = options.out.join(figure.file);
        let title = format!(
            "{} (moving average over {} games, 95% band)",
            figure.title, figure.window
        );
        draw_bands(&path, &title, figure.y_desc, &curves, &phases, options.size)
            .with_context(|| format!("drawing {}", path.display()))?;
        written.push(path);
    }
    let path = options.out.join("losses.png");
    draw_losses(&path, &runs, options.size)
        .with_context(|| format!("drawing {}", path.display()))?;
    written.push(path);
    Ok(written)
}

/// Checks `options`' windows and reads the metrics of every run in `run_dirs`.
fn read_runs(run_dirs: &[PathBuf], options: &PlotOptions) -> anyhow::Result<Vec<Run>> {
    if run_dirs.is_empty() {
        bail!("no run directory given");
    }
    if options.window == 0 || options.length_window == 0 {
        bail!("the moving-average windows must be at least 1 game");
    }
    run_dirs.iter().map(|d| metrics::read(d)).collect()
}

/// One band figure: the file it is written to, its title and y axis, its moving-average
/// window in games, and what it plots of each game.
struct BandFigure {
    file: &'static str,
    title: &'static str,
    y_desc: &'static str,
    window: usize,
    value: GameValue,
}

/// The band figures of the module doc, in its order, with `options`' windows.
fn band_figures(options: &PlotOptions) -> [BandFigure; 6] {
    let w = options.window;
    [
        BandFigure {
            file: "env_reward.png",
            title: "Environment reward",
            y_desc: "environment reward",
            window: w,
            value: |g| g.env_reward,
        },
        BandFigure {
            file: "total_reward.png",
            title: "Total reward R (Eq. 1)",
            y_desc: "total reward",
            window: w,
            value: |g| g.total_reward,
        },
        BandFigure {
            file: "intermediate_reward.png",
            title: "Intermediate reward T",
            y_desc: "intermediate reward",
            window: w,
            value: |g| g.intermediate_reward,
        },
        BandFigure {
            file: "game_length.png",
            title: "Game length",
            y_desc: "steps per game",
            window: options.length_window,
            value: |g| g.length,
        },
        BandFigure {
            file: "win_rate.png",
            title: "Win rate",
            y_desc: "fraction of games won",
            window: w,
            value: |g| if g.result == "win" { 1.0 } else { 0.0 },
        },
        BandFigure {
            file: "exploration_reward.png",
            title: "Exploration reward (mean over both learning seats)",
            y_desc: "exploration reward",
            window: w,
            value: |g| g.explore_reward,
        },
    ]
}

/// `run`'s line in `figure`: the moving band of its games' values, thinned to about
/// `max_points` points.
fn curve<'a>(run: &'a Run, figure: &BandFigure, max_points: usize) -> Curve<'a> {
    let window = figure.window;
    let values: Vec<f64> = run.games.iter().map(figure.value).collect();
    // The first games' windows are too short to mean much (and their swings would set the
    // y range): a curve starts where its window holds a tenth of `window` games, or at its
    // last game for a shorter run.
    let skip = (window / 10).max(1).min(values.len()) - 1;
    let points: Vec<(f64, Band)> = run
        .games
        .iter()
        .map(|g| g.index as f64)
        .zip(moving_band(&values, window))
        .skip(skip)
        .collect();
    Curve {
        name: &run.name,
        points: thin(&points, max_points),
    }
}

/// What a band figure plots of each game.
type GameValue = fn(&Game) -> f64;

/// What a losses panel plots of each update (`None`: no point).
type UpdateValue = fn(&Update) -> Option<f64>;

/// At most about `max` of `points`, evenly spaced, the last one always kept: a moving
/// average over thousands of games has no detail finer than a pixel column.
fn thin<T: Copy>(points: &[T], max: usize) -> Vec<T> {
    let stride = points.len().div_ceil(max.max(1)).max(1);
    let mut out: Vec<T> = points.iter().step_by(stride).copied().collect();
    if let Some(&last) = points.last() {
        if !(points.len() - 1).is_multiple_of(stride) {
            out.push(last);
        }
    }
    out
}

/// One run's line in a band figure.
struct Curve<'a> {
    name: &'a str,
    points: Vec<(f64, Band)>,
}

/// The axis range covering `values`, padded by 5%; a point or nothing gets a unit range.
fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return 0.0..1.0;
    }
    if hi - lo < 1e-12 {
        return lo - 0.5..hi + 0.5;
    }
    let pad = 0.05 * (hi - lo);
    lo - pad..hi + pad
}

/// The x range of games `xs` (no padding: the curves start and end at the frame).
fn game_range(xs: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        0.0..1.0
    } else if hi - lo < 1.0 {
        lo..lo + 1.0
    } else {
        lo..hi
    }
}

/// The plotting canvas of every figure.
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Splits `root` into the plot (left) and a legend strip (right) wide enough for `names`
/// (at most a third of the width), and draws the legend: one colored line and name per run.
fn with_legend<'a>(root: &Area<'a>, names: &[&str]) -> anyhow::Result<Area<'a>> {
    let font: TextStyle = ("sans-serif", 16).into();
    let widest = names
        .iter()
        .map(|n| root.estimate_text_size(n, &font).map(|s| s.0))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .max()
        .unwrap_or(0);
    let width = root.dim_in_pixel().0;
    let strip = (widest + 56).min(width / 3);
    let (plot, legend) = root.split_horizontally(width - strip);
    for (i, name) in names.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let y = 70 + 24 * i as i32;
        legend.draw(&PathElement::new([(6, y), (32, y)], color.stroke_width(3)))?;
        legend.draw(&Text::new(name.to_string(), (40, y - 9), font.clone()))?;
    }
    Ok(plot)
}

/// Tick labels for an axis spanning `span`: enough decimals for about ten ticks, and no
/// "-0.0".
fn tick_label(value: f64, span: f64) -> String {
    let decimals = (-(span / 10.0).log10().floor()).clamp(0.0, 6.0) as usize;
    let value = if value.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        value
    };
    format!("{value:.decimals$}")
}

/// A band figure: per curve a translucent band and its mean line; the phase starts as dashed
/// vertical lines with their names (on two alternating rows, so close starts stay legible).
fn draw_bands(
    path: &Path,
    title: &str,
    y_desc: &str,
    curves: &[Curve],
    phases: &[(f64, &str)],
    size: (u32, u32),
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let names: Vec<&str> = curves.iter().map(|c| c.name).collect();
    let area = with_legend(&root, &names)?;
    let x_range = game_range(curves.iter().flat_map(|c| c.points.iter().map(|p| p.0)));
    let y_range = padded_range(curves.iter().flat_map(|c| {
        c.points
            .iter()
            .flat_map(|(_, b)| [b.mean - b.half_width, b.mean + b.half_width])
    }));
    let (y0, y1) = (y_range.start, y_range.end);
    let mut chart = ChartBuilder::on(&area)
        .caption(title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x_range, y_range)?;
    let y_label = |v: &f64| tick_label(*v, y1 - y0);
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("game (RL phase, warm-up included)")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&y_label)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()?;
    for (i, &(x, name)) in phases.iter().enumerate() {
        if i > 0 {
            chart.draw_series(DashedLineSeries::new(
                [(x, y0), (x, y1)],
                8,
                6,
                BLACK.mix(0.6).stroke_width(1),
            ))?;
        }
        chart.draw_series(std::iter::once(
            EmptyElement::at((x, y1))
                + Text::new(
                    name.to_string(),
                    (4, 4 + 16 * (i as i32 % 2)),
                    ("sans-serif", 14).into_font().color(&BLACK.mix(0.7)),
                ),
        ))?;
    }
    for (i, curve) in curves.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        if curve.points.len() > 1 {
            let band: Vec<(f64, f64)> = curve
                .points
                .iter()
                .map(|&(x, b)| (x, b.mean + b.half_width))
                .chain(
                    curve
                        .points
                        .iter()
                        .rev()
                        .map(|&(x, b)| (x, b.mean - b.half_width)),
                )
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))?;
        }
        chart.draw_series(LineSeries::new(
            curve.points.iter().map(|&(x, b)| (x, b.mean)),
            color.stroke_width(2),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// Four panels (policy loss, value loss, entropy, approx. KL), one line per run, x = games
/// played when the update ran; warm-up (value-only) updates have only a value loss.
fn draw_losses(path: &Path, runs: &[Run], size: (u32, u32)) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled("PPO updates", ("sans-serif", 24))?;
    let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
    let area = with_legend(&root, &names)?;
    let panels: [(&str, UpdateValue); 4] = [
        ("policy loss", |u| u.policy_loss.filter(|_| !u.value_only)),
        ("value loss", |u| u.value_loss),
        ("entropy", |u| u.entropy.filter(|_| !u.value_only)),
        ("approx. KL", |u| u.approx_kl.filter(|_| !u.value_only)),
    ];
    for (panel, (name, value)) in area.split_evenly((2, 2)).iter().zip(panels) {
        let series: Vec<Vec<(f64, f64)>> = runs
            .iter()
            .map(|r| {
                r.updates
                    .iter()
                    .filter_map(|u| Some((u.games as f64, value(u).filter(|v| v.is_finite())?)))
                    .collect()
            })
            .collect();
        let x_range = game_range(series.iter().flatten().map(|p| p.0));
        let y_range = padded_range(series.iter().flatten().map(|p| p.1));
        let span = y_range.end - y_range.start;
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x_range, y_range)?;
        let y_label = |v: &f64| tick_label(*v, span);
        chart
            .configure_mesh()
            .light_line_style(WHITE)
            .x_desc("games played")
            .y_desc(name)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        for (i, points) in series.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            chart.draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(1),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}

/// Registers the plots' font with plotters (once per process; the first outcome sticks).
fn register_font() -> anyhow::Result<()> {
    static FONT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    let outcome = FONT.get_or_init(|| {
        let candidates: Vec<&Path> = FONT_CANDIDATES.iter().map(Path::new).collect();
        let path = locate_font(
            std::env::var_os(FONT_ENV).map(PathBuf::from),
            &candidates,
            Path::new(FONT_ROOT),
        )
        .map_err(|e| format!("{e:#}"))?;
        let bytes = std::fs::read(&path).map_err(|e| format!("reading {}: {e}", path.display()))?;
        // plotters keeps fonts for the whole process and wants `'static` bytes: leaked once.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).map_err(|_| {
            format!(
                "{}: not a TrueType/OpenType font (set {FONT_ENV} to a .ttf file)",
                path.display()
            )
        })?;
        Ok(path)
    });
    outcome
        .as_ref()
        .map(|_| ())
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The font file for the plots: `override_path` (from [`FONT_ENV`]) if given, else the first
/// existing `candidates` entry, else the first `.ttf` under `root` (in name order).
fn locate_font(
    override_path: Option<PathBuf>,
    candidates: &[&Path],
    root: &Path,
) -> anyhow::Result<PathBuf> {
    if let Some(p) = override_path {
        if p.is_file() {
            return Ok(p);
        }
        bail!("{FONT_ENV}={}: no such font file", p.display());
    }
    if let Some(p) = candidates.iter().find(|p| p.is_file()) {
        return Ok(p.to_path_buf());
    }
    find_ttf(root).ok_or_else(|| {
        anyhow::anyhow!(
            "no font found for the plots' text (looked for {} and any .ttf under {}): install \
             one (Debian: `apt-get install fonts-dejavu-core`) or set {FONT_ENV}=/path/to/font.ttf",
            candidates
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            root.display()
        )
    })
}

/// The first `.ttf` file under `dir`, depth first in name order; unreadable folders are
/// skipped.
fn find_ttf(dir: &Path) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| Some(e.ok()?.path()))
        .collect();
    entries.sort();
    entries.into_iter().find_map(|p| {
        if p.is_dir() {
            find_ttf(&p)
        } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("ttf")) {
            Some(p)
        } else {
            None
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::tests::write_run;

    fn assert_band(b: Band, mean: f64, half_width: f64) {
        assert!(
            (b.mean - mean).abs() < 1e-12 && (b.half_width - half_width).abs() < 1e-12,
            "{b:?} != mean {mean}, half-width {half_width}"
        );
    }

    #[test]
    fn moving_band_by_hand() {
        let b = moving_band(&[1.0, 2.0, 3.0, 4.0, 5.0], 3);
        assert_eq!(b.len(), 5);
        assert_band(b[0], 1.0, 0.0);
        // [1, 2]: s² = (0.25 + 0.25) / 1 = 0.5, half = 1.96·√(0.5/2) = 0.98.
        assert_band(b[1], 1.5, 0.98);
        // [1, 2, 3]: s² = (1 + 0 + 1) / 2 = 1, half = 1.96/√3.
        assert_band(b[2], 2.0, 1.96 / 3f64.sqrt());
        assert_band(b[3], 3.0, 1.96 / 3f64.sqrt());
        assert_band(b[4], 4.0, 1.96 / 3f64.sqrt());
        // Wins as 0/1: [1, 0, 1, 1] → p = 0.75, s² = (3·0.0625 + 0.5625)/3 = 0.25, half = 1.96·0.25.
        assert_band(moving_band(&[1.0, 0.0, 1.0, 1.0], 4)[3], 0.75, 0.49);
        // Window 1: the values themselves, no band; constants: no band.
        for (b, v) in moving_band(&[3.0, -1.0, 7.5], 1)
            .iter()
            .zip([3.0, -1.0, 7.5])
        {
            assert_band(*b, v, 0.0);
        }
        assert!(moving_band(&[2.0; 10], 4).iter().all(|b| *b
            == Band {
                mean: 2.0,
                half_width: 0.0
            }));
        assert!(moving_band(&[], 5).is_empty());
    }

    #[test]
    fn moving_band_matches_direct_computation() {
        // Large offset (game lengths) and many windows slid: running sums stay exact enough.
        let mut x = 12345u64;
        let values: Vec<f64> = (0..3000)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                800.0 + (x >> 40) as f64 / (1u64 << 24) as f64 * 50.0
            })
            .collect();
        let window = 200;
        for (i, b) in moving_band(&values, window).iter().enumerate() {
            let w = &values[(i + 1).saturating_sub(window)..=i];
            let n = w.len() as f64;
            let mean = w.iter().sum::<f64>() / n;
            let half = if w.len() > 1 {
                let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
                1.96 * (var / n).sqrt()
            } else {
                0.0
            };
            assert!((b.mean - mean).abs() < 1e-9, "mean at {i}");
            assert!((b.half_width - half).abs() < 1e-9, "half-width at {i}");
        }
    }

    #[test]
    fn thin_keeps_ends() {
        let p: Vec<u32> = (0..10).collect();
        assert_eq!(thin(&p, 100), p);
        assert_eq!(thin(&p, 5), vec![0, 2, 4, 6, 8, 9]);
        assert_eq!(thin(&p, 3), vec![0, 4, 8, 9]);
        assert_eq!(thin(&p[..1], 3), vec![0]);
        assert!(thin::<u32>(&[], 3).is_empty());
    }

    /// Width and height from a PNG's IHDR chunk, after checking the signature.
    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 24, "{}: too short", path.display());
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{}: no PNG signature",
            path.display()
        );
        assert_eq!(&bytes[12..16], b"IHDR", "{}", path.display());
        let be = |b: &[u8]| u32::from_be_bytes(b.try_into().unwrap());
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    #[test]
    fn plots_two_runs() {
        let tmp = tempfile::tempdir().unwrap();
        let runs = [tmp.path().join("agent0"), tmp.path().join("agent20")];
        write_run(&runs[0], 400, 1);
        write_run(&runs[1], 300, 2);
        let out = tmp.path().join("plots");
        let options = PlotOptions {
            out: out.clone(),
            window: 50,
            length_window: 100,
            size: (640, 400),
        };
        let files = plot(&runs, &options).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "env_reward.png",
                "total_reward.png",
                "intermediate_reward.png",
                "game_length.png",
                "win_rate.png",
                "exploration_reward.png",
                "losses.png"
            ]
        );
        for f in &files {
            assert_eq!(f.parent(), Some(out.as_path()));
            assert_eq!(png_size(f), (640, 400), "{}", f.display());
        }
    }

    #[test]
    fn empty_run_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(
            tmp.path().join("metrics.jsonl"),
            "{\"kind\":\"checkpoint\",\"games\":0,\"file\":\"a.onnx\",\"label\":\"start\"}\n",
        )
        .unwrap();
        let options = PlotOptions {
            out: tmp.path().join("plots"),
            window: 10,
            length_window: 10,
            size: DEFAULT_SIZE,
        };
        let e = format!(
            "{:#}",
            plot(&[tmp.path().to_path_buf()], &options).unwrap_err()
        );
        assert!(e.contains("no game lines"), "{e}");
        assert!(!options.out.exists(), "nothing written for a failed run");

        let missing = tmp.path().join("nope");
        let e = format!("{:#}", plot(&[missing], &options).unwrap_err());
        assert!(e.contains("nope") && e.contains("metrics.jsonl"), "{e}");
    }

    #[test]
    fn font_lookup() {
        let tmp = tempfile::tempdir().unwrap();
        let e = format!(
            "{:#}",
            locate_font(Some(tmp.path().join("x.ttf")), &[], tmp.path()).unwrap_err()
        );
        assert!(e.contains(FONT_ENV) && e.contains("x.ttf"), "{e}");
        let e = format!(
            "{:#}",
            locate_font(None, &[Path::new("/nonexistent/a.ttf")], tmp.path()).unwrap_err()
        );
        assert!(
            e.contains("fonts-dejavu-core") && e.contains(FONT_ENV),
            "{e}"
        );
        // The first candidate that exists, else any .ttf under the root (case-insensitive).
        let nested = tmp.path().join("b/c");
        std::fs::create_dir_all(&nested).unwrap();
        std::fs::write(nested.join("Font.TTF"), b"x").unwrap();
        std::fs::write(tmp.path().join("a.txt"), b"x").unwrap();
        assert_eq!(
            locate_font(None, &[], tmp.path()).unwrap(),
            nested.join("Font.TTF")
        );
        let cand = tmp.path().join("a.txt");
        assert_eq!(locate_font(None, &[&cand], tmp.path()).unwrap(), cand);
    }
}

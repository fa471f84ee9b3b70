//! driftfleet's figures as PNG: flow fields (speed colour map with a colour bar in m/s,
//! arrows for direction, land in grey, axes in metres) and trajectories over a field.
//! Drawing only; the numbers come from the science crates.

use std::path::{Path, PathBuf};
use std::sync::Once;

use driftfleet_ocean::{FlowField, Grid, Point};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use thiserror::Error;

mod study;
pub use study::{BandSeries, SweepPanel, boxplot_png, rmse_bands_png, sweep_png};

mod colour;
pub use colour::viridis;

#[derive(Debug, Error)]
pub enum FigureError {
    #[error("drawing {}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
}

const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
pub(crate) const LAND: RGBColor = RGBColor(150, 150, 150);

/// Plotters draws text with the embedded DejaVu Sans, so figures need no system fonts.
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is compiled in; failing to parse it is a build defect, not user input.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

pub(crate) fn draw_err(path: &Path, e: impl std::fmt::Display) -> FigureError {
    FigureError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

type MapChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart over the grid's extent in metres. With `axes`, it draws the title and the
/// labelled axes; without, it is an overlay that lines up with a chart drawn with axes
/// on the same area (same margins and label areas).
fn map_chart<'a, 'b>(
    path: &Path,
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    g: &Grid,
    title: &str,
    axes: bool,
) -> Result<MapChart<'a, 'b>, FigureError> {
    let (x0, y0) = (g.origin.x_m, g.origin.y_m);
    let mut chart = ChartBuilder::on(area)
        .caption(if axes { title } else { " " }, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x0 + g.width_m(), y0..y0 + g.height_m())
        .map_err(|e| draw_err(path, e))?;
    if axes {
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| draw_err(path, e))?;
    }
    Ok(chart)
}
/// Two map panels side by side, each with its colour bar: (root, (left map, left bar),
/// (right map, right bar)).
#[allow(clippy::type_complexity)]
fn side_by_side<'a>(
    path: &'a Path,
    g: &Grid,
    panel_w: u32,
    max_h: f64,
) -> Result<
    (
        DrawingArea<BitMapBackend<'a>, Shift>,
        [(
            DrawingArea<BitMapBackend<'a>, Shift>,
            DrawingArea<BitMapBackend<'a>, Shift>,
        ); 2],
    ),
    FigureError,
> {
    let plot_h = ((panel_w as f64) * g.height_m() / g.width_m())
        .round()
        .clamp(200.0, max_h) as u32;
    let root = BitMapBackend::new(path, (2 * (panel_w + 250), plot_h + 110)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (left, right) = root.split_horizontally(panel_w + 250);
    let l = left.split_horizontally(panel_w + 110);
    let r = right.split_horizontally(panel_w + 110);
    Ok((root, [l, r]))
}

/// What to draw over a field.
#[derive(Debug, Clone, Default)]
pub struct FieldPlot<'a> {
    pub title: String,
    /// One arrow every this many cells (0: choose so about 30 arrows span the width).
    pub arrows_every: usize,
    /// Tracks drawn over the field, each a polyline, with a marker at its start.
    pub tracks: Vec<&'a [Point]>,
}

/// The posterior side by side: the mean field (speed colours, arrows) and the variance
/// (0 … the prior variance), each with its colour bar.
pub fn mean_and_variance_png(
    path: &Path,
    mean: &FlowField,
    variance: &[f64],
    prior_variance: f64,
    title: &str,
) -> Result<(), FigureError> {
    register_font();
    let (root, [(lmain, lbar), (rmain, rbar)]) = side_by_side(path, mean.grid(), 700, 1200.0)?;
    let vmax = speed_scale(mean);
    let plot = FieldPlot {
        title: format!("{title}: posterior mean"),
        arrows_every: 0,
        tracks: vec![],
    };
    draw_field(path, &lmain, mean, vmax, &plot)?;
    colour_bar(path, &lbar, vmax, "speed (m/s)")?;
    let vmax = if prior_variance > 0.0 { prior_variance } else { 1.0 };
    draw_scalar(
        path,
        &rmain,
        mean,
        variance,
        vmax,
        &format!("{title}: posterior variance"),
    )?;
    colour_bar(path, &rbar, vmax, "variance ((m/s)²)")?;
    root.present().map_err(|e| draw_err(path, e))
}

/// A scalar map over `field`'s grid (land grey), values scaled by `vmax`.
fn draw_scalar(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    field: &FlowField,
    values: &[f64],
    vmax: f64,
    title: &str,
) -> Result<(), FigureError> {
    let g = field.grid();
    let mut chart = map_chart(path, area, g, title, true)?;
    paint_cells(path, &mut chart, field, |k| values[k], vmax)
}

/// One rectangle per cell, coloured by `value(k) / vmax`; land and non-finite values grey.
fn paint_cells(
    path: &Path,
    chart: &mut MapChart<'_, '_>,
    field: &FlowField,
    value: impl Fn(usize) -> f64,
    vmax: f64,
) -> Result<(), FigureError> {
    let g = field.grid();
    let (x0, y0, r) = (g.origin.x_m, g.origin.y_m, g.cell_size_m);
    chart
        .draw_series((0..g.len()).map(|k| {
            let (i, j) = g.cell(k);
            let v = value(k);
            let colour = if field.water()[k] && v.is_finite() {
                viridis(v / vmax)
            } else {
                LAND
            };
            let (cx, cy) = (x0 + i as f64 * r, y0 + j as f64 * r);
            Rectangle::new([(cx, cy), (cx + r, cy + r)], colour.filled())
        }))
        .map_err(|e| draw_err(path, e))?;
    Ok(())
}

/// The reward map (negative rewards shown as 0) with its colour bar.
fn reward_panel(
    path: &Path,
    (map, bar): (
        &DrawingArea<BitMapBackend<'_>, Shift>,
        &DrawingArea<BitMapBackend<'_>, Shift>,
    ),
    field: &FlowField,
    reward: &[f64],
    title: &str,
) -> Result<(), FigureError> {
    let rmax = reward.iter().copied().filter(|x| x.is_finite()).fold(1e-9, f64::max);
    let shown: Vec<f64> = reward.iter().map(|x| x.max(0.0)).collect();
    draw_scalar(path, map, field, &shown, rmax, title)?;
    colour_bar(path, bar, rmax, "reward")
}

/// The top of a speed colour scale: the field's fastest speed (1 m/s for still water).
fn speed_scale(field: &FlowField) -> f64 {
    let (_, vmax) = field.speed_range_mps();
    if vmax > 0.0 { vmax } else { 1.0 }
}

/// Draws `field` (and any tracks) to a PNG at `path`.
pub fn field_png(path: &Path, field: &FlowField, plot: &FieldPlot<'_>) -> Result<(), FigureError> {
    register_font();
    let g = field.grid();
    let plot_w = 900u32;
    let plot_h = ((plot_w as f64) * g.height_m() / g.width_m())
        .round()
        .clamp(200.0, 1400.0) as u32;
    let root = BitMapBackend::new(path, (plot_w + 250, plot_h + 110)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (main, bar) = root.split_horizontally(plot_w + 110);
    let vmax = speed_scale(field);
    draw_field(path, &main, field, vmax, plot)?;
    colour_bar(path, &bar, vmax, "speed (m/s)")?;
    root.present().map_err(|e| draw_err(path, e))
}

fn draw_field(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    field: &FlowField,
    vmax: f64,
    plot: &FieldPlot<'_>,
) -> Result<(), FigureError> {
    let g = field.grid();
    let mut chart = map_chart(path, area, g, &plot.title, true)?;
    paint_cells(
        path,
        &mut chart,
        field,
        |k| field.u_mps()[k].hypot(field.v_mps()[k]),
        vmax,
    )?;
    let r = g.cell_size_m;
    let every = if plot.arrows_every > 0 {
        plot.arrows_every
    } else {
        (g.cols / 30).max(1)
    };
    let len_max = 0.9 * every as f64 * r;
    let mut arrows = Vec::new();
    for j in (every / 2..g.rows).step_by(every) {
        for i in (every / 2..g.cols).step_by(every) {
            let k = g.index(i, j);
            if !field.water()[k] {
                continue;
            }
            let (u, v) = (field.u_mps()[k], field.v_mps()[k]);
            let s = u.hypot(v);
            if s <= 0.0 {
                continue;
            }
            let c = g.cell_centre(i, j);
            let l = len_max * (0.25 + 0.75 * s / vmax);
            let (dx, dy) = (u / s * l, v / s * l);
            let tail = (c.x_m - 0.5 * dx, c.y_m - 0.5 * dy);
            let tip = (c.x_m + 0.5 * dx, c.y_m + 0.5 * dy);
            // Arrowhead: two short strokes back from the tip at ±25°.
            let h = 0.3 * l;
            let (ca, sa) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
            let (bx, by) = (-u / s * h, -v / s * h);
            let left = (tip.0 + ca * bx - sa * by, tip.1 + sa * bx + ca * by);
            let right = (tip.0 + ca * bx + sa * by, tip.1 - sa * bx + ca * by);
            arrows.push(PathElement::new(vec![tail, tip], WHITE.stroke_width(1)));
            arrows.push(PathElement::new(vec![left, tip, right], WHITE.stroke_width(1)));
        }
    }
    chart.draw_series(arrows).map_err(|e| draw_err(path, e))?;
    for (n, t) in plot.tracks.iter().enumerate() {
        let colour = Palette99::pick(n).mix(0.95);
        chart
            .draw_series(std::iter::once(PathElement::new(
                t.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                colour.stroke_width(2),
            )))
            .map_err(|e| draw_err(path, e))?;
        if let Some(s) = t.first() {
            chart
                .draw_series(std::iter::once(Circle::new((s.x_m, s.y_m), 4, RED.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    Ok(())
}

/// A vertical colour bar for values 0…vmax.
pub(crate) fn colour_bar(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    vmax: f64,
    label: &str,
) -> Result<(), FigureError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(45)
        .margin_bottom(55)
        .margin_left(10)
        .margin_right(10)
        .right_y_label_area_size(75)
        .build_cartesian_2d(0.0..1.0, 0.0..vmax)
        .map_err(|e| draw_err(path, e))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    let n = 200;
    chart
        .draw_series((0..n).map(|k| {
            let a = vmax * k as f64 / n as f64;
            let b = vmax * (k + 1) as f64 / n as f64;
            Rectangle::new([(0.0, a), (1.0, b)], viridis(a / vmax).filled())
        }))
        .map_err(|e| draw_err(path, e))?;
    Ok(())
}

/// Curves of RMSE (m/s) against mission time (min), one per named series.
pub fn rmse_png(path: &Path, title: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<(), FigureError> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let t_max = series.iter().flat_map(|s| s.1.iter().map(|p| p.0)).fold(1.0, f64::max);
    let r_max = series.iter().flat_map(|s| s.1.iter().map(|p| p.1)).fold(0.01, f64::max) * 1.05;
    let mut chart = rmse_chart(&root, path, title, t_max, r_max)?;
    for (n, (name, pts)) in series.iter().enumerate() {
        let colour = Palette99::pick(n).to_rgba();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(|e| draw_err(path, e))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    legend(&mut chart, path, None)?;
    root.present().map_err(|e| draw_err(path, e))
}

/// A chart of two f64 axes on `root` with the house caption, margin and label areas.
pub(crate) type XyChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(crate) fn xy_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    path: &Path,
    title: &str,
    x_label_area: u32,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<XyChart<'a, 'b>, FigureError> {
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(x_label_area)
        .y_label_area_size(65)
        .build_cartesian_2d(x, y)
        .map_err(|e| draw_err(path, e))
}

/// RMSE (m/s, from 0 to `r_max`) against mission time (min, 0 to `t_max`), axes drawn.
pub(crate) fn rmse_chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    path: &Path,
    title: &str,
    t_max: f64,
    r_max: f64,
) -> Result<XyChart<'a, 'b>, FigureError> {
    let mut chart = xy_chart(root, path, title, 45, 0.0..t_max, 0.0..r_max)?;
    chart
        .configure_mesh()
        .x_desc("mission time (min)")
        .y_desc("RMSE of the flow estimate (m/s)")
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    Ok(chart)
}

/// The series' legend in the house style (at `position`, or plotters' default).
pub(crate) fn legend<'a, 'b: 'a>(
    chart: &mut XyChart<'a, 'b>,
    path: &Path,
    position: Option<SeriesLabelPosition>,
) -> Result<(), FigureError> {
    let mut labels = chart.configure_series_labels();
    if let Some(p) = position {
        labels.position(p);
    }
    labels
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| draw_err(path, e))
}

/// A mission's final state, as in the paper's Figure 4: each ASV's path with its sample
/// points over the final reward map, the true field, the estimated field, and the error
/// map `error_mps` (|V̂ − V|, m/s, computed by the caller).
#[allow(clippy::too_many_arguments)]
pub fn final_state_png(
    path: &Path,
    truth: &FlowField,
    estimate: &FlowField,
    reward: &[f64],
    error_mps: &[f64],
    asv_paths: &[Vec<Point>],
    drifter_tracks: &[Vec<Point>],
    title: &str,
) -> Result<(), FigureError> {
    register_font();
    let g = truth.grid();
    let panel_w = 560u32;
    let plot_h = ((panel_w as f64) * g.height_m() / g.width_m())
        .round()
        .clamp(200.0, 1000.0) as u32;
    let root = BitMapBackend::new(path, (2 * (panel_w + 250), 2 * (plot_h + 110))).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let panels = root.split_evenly((2, 2));
    let vmax = speed_scale(truth);
    // (a) path over the reward map.
    let (m, b) = panels[0].split_horizontally(panel_w + 110);
    reward_panel(
        path,
        (&m, &b),
        truth,
        reward,
        &format!(
            "{title}: {} over the final reward map",
            if asv_paths.len() > 1 { "ASV paths" } else { "ASV path" }
        ),
    )?;
    overlay_tracks(path, &m, truth, asv_paths, drifter_tracks)?;
    // (b) true field, (c) estimate.
    let (m, b) = panels[1].split_horizontally(panel_w + 110);
    draw_field(
        path,
        &m,
        truth,
        vmax,
        &FieldPlot {
            title: "true field".into(),
            ..FieldPlot::default()
        },
    )?;
    colour_bar(path, &b, vmax, "speed (m/s)")?;
    let (m, b) = panels[2].split_horizontally(panel_w + 110);
    draw_field(
        path,
        &m,
        estimate,
        vmax,
        &FieldPlot {
            title: "estimated field".into(),
            ..FieldPlot::default()
        },
    )?;
    colour_bar(path, &b, vmax, "speed (m/s)")?;
    // (d) error magnitude.
    let emax = error_mps.iter().copied().filter(|e| e.is_finite()).fold(1e-9, f64::max);
    let (m, b) = panels[3].split_horizontally(panel_w + 110);
    draw_scalar(path, &m, truth, error_mps, emax, "error |V̂ − V|")?;
    colour_bar(path, &b, emax, "error (m/s)")?;
    root.present().map_err(|e| draw_err(path, e))
}

/// Each ASV's path (black) with its sample points and drifter tracks (white) drawn over a
/// panel already showing the grid.
fn overlay_tracks(
    path: &Path,
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    field: &FlowField,
    asv_paths: &[Vec<Point>],
    drifter_tracks: &[Vec<Point>],
) -> Result<(), FigureError> {
    let mut chart = map_chart(path, area, field.grid(), "", false)?;
    for t in drifter_tracks {
        chart
            .draw_series(std::iter::once(PathElement::new(
                t.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                WHITE.stroke_width(2),
            )))
            .map_err(|e| draw_err(path, e))?;
    }
    for asv_path in asv_paths {
        chart
            .draw_series(std::iter::once(PathElement::new(
                asv_path.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                BLACK.stroke_width(1),
            )))
            .map_err(|e| draw_err(path, e))?;
        chart
            .draw_series(
                asv_path
                    .iter()
                    .map(|p| Circle::new((p.x_m, p.y_m), 2, MAGENTA.filled())),
            )
            .map_err(|e| draw_err(path, e))?;
        if let Some(p) = asv_path.last() {
            chart
                .draw_series(std::iter::once(Circle::new((p.x_m, p.y_m), 5, RED.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    Ok(())
}

/// Drifters' true tracks (white) against the tracks predicted from the same release
/// points, at release (red, dashed) and later (orange, dashed), over the true field: how
/// far the estimate's predictions were from where the drifters went, and how that changed.
/// Each entry is `[true, predicted at release, predicted later]`.
pub fn tracks_png(path: &Path, truth: &FlowField, tracks: &[[Vec<Point>; 3]], title: &str) -> Result<(), FigureError> {
    register_font();
    let g = truth.grid();
    let plot_w = 900u32;
    let plot_h = ((plot_w as f64) * g.height_m() / g.width_m())
        .round()
        .clamp(200.0, 1400.0) as u32;
    let root = BitMapBackend::new(path, (plot_w + 250, plot_h + 110)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (main, bar) = root.split_horizontally(plot_w + 110);
    let vmax = speed_scale(truth);
    draw_field(
        path,
        &main,
        truth,
        vmax,
        &FieldPlot {
            title: title.to_string(),
            arrows_every: 0,
            tracks: vec![],
        },
    )?;
    colour_bar(path, &bar, vmax, "speed (m/s)")?;
    let mut chart = map_chart(path, &main, g, "", false)?;
    for [truth_track, at_release, later] in tracks {
        chart
            .draw_series(std::iter::once(PathElement::new(
                truth_track.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                WHITE.stroke_width(2),
            )))
            .map_err(|e| draw_err(path, e))?;
        for (predicted, colour) in [(at_release, RED), (later, RGBColor(255, 160, 0))] {
            chart
                .draw_series(std::iter::once(plotters::element::DashedPathElement::new(
                    predicted.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                    6,
                    4,
                    colour.stroke_width(2),
                )))
                .map_err(|e| draw_err(path, e))?;
        }
        if let Some(s) = truth_track.first() {
            chart
                .draw_series(std::iter::once(Circle::new((s.x_m, s.y_m), 5, RED.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    root.present().map_err(|e| draw_err(path, e))
}

/// A deployment decision, as in the paper's Figure 3: the estimated field with proposals
/// (crosses sized by score), their predicted tracks and the predicted tracks of the
/// drifters already deployed (grey), and the reward map with the comparison path (red)
/// and the chosen path (black).
#[allow(clippy::too_many_arguments)]
pub fn decision_png(
    path: &Path,
    estimate: &FlowField,
    reward: &[f64],
    asv: Point,
    proposals: &[(Point, f64, Vec<Point>)],
    deployed: &[Vec<Point>],
    comparison: &[Point],
    chosen: &[Point],
    title: &str,
) -> Result<(), FigureError> {
    register_font();
    let g = estimate.grid();
    let (root, [(lm, lb), (rm, rb)]) = side_by_side(path, g, 640, 1000.0)?;
    let vmax = speed_scale(estimate);
    let tracks: Vec<&[Point]> = proposals.iter().map(|p| p.2.as_slice()).collect();
    draw_field(
        path,
        &lm,
        estimate,
        vmax,
        &FieldPlot {
            title: format!("{title}: proposals"),
            arrows_every: 0,
            tracks,
        },
    )?;
    colour_bar(path, &lb, vmax, "speed (m/s)")?;
    reward_panel(
        path,
        (&rm, &rb),
        estimate,
        reward,
        "reward map, comparison (red) and chosen (black) paths",
    )?;
    let smax = proposals.iter().map(|p| p.1).fold(1e-9, f64::max);
    {
        let mut chart = map_chart(path, &lm, g, "", false)?;
        for t in deployed {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    t.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>(),
                    RGBColor(110, 110, 110).stroke_width(3),
                )))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    for area in [&lm, &rm] {
        let mut chart = map_chart(path, area, g, "", false)?;
        chart
            .draw_series(proposals.iter().map(|p| {
                Cross::new(
                    (p.0.x_m, p.0.y_m),
                    (4.0 + 10.0 * p.1.max(0.0) / smax) as i32,
                    MAGENTA.stroke_width(3),
                )
            }))
            .map_err(|e| draw_err(path, e))?;
        for (pts, colour) in [(comparison, RED), (chosen, BLACK)] {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    std::iter::once((asv.x_m, asv.y_m))
                        .chain(pts.iter().map(|p| (p.x_m, p.y_m)))
                        .collect::<Vec<_>>(),
                    colour.stroke_width(3),
                )))
                .map_err(|e| draw_err(path, e))?;
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(asv.x_m - 5.0, asv.y_m - 5.0), (asv.x_m + 5.0, asv.y_m + 5.0)],
                RED.filled(),
            )))
            .map_err(|e| draw_err(path, e))?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Width, height and RGB pixels of a PNG.
    fn decode(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
        let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let px = buf[..info.buffer_size()]
            .chunks(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        (info.width, info.height, px)
    }

    fn count(px: &[[u8; 3]], c: RGBColor) -> usize {
        px.iter().filter(|p| **p == [c.0, c.1, c.2]).count()
    }

    #[test]
    fn field_figure_colours_cells_by_speed_and_land_grey() {
        // 40 × 20 cells: the west half still water, the east half 0.3 m/s (the fastest,
        // so the top of the scale), a 10 × 10 block of land in the east.
        let g = Grid::new(40, 20, 5.0, Point::default()).unwrap();
        let u: Vec<f64> = (0..g.len()).map(|k| if g.cell(k).0 < 20 { 0.0 } else { 0.3 }).collect();
        let land: Vec<bool> = (0..g.len()).map(|k| g.cell(k).0 >= 30 && g.cell(k).1 < 10).collect();
        let f = FlowField::all_water(g, u, vec![0.0; g.len()])
            .unwrap()
            .with_land(&land)
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.png");
        let track = [Point::new(20.0, 20.0), Point::new(150.0, 80.0)];
        field_png(
            &p,
            &f,
            &FieldPlot {
                title: "test".into(),
                arrows_every: 10,
                tracks: vec![&track],
            },
        )
        .unwrap();
        let (w, h, px) = decode(&p);
        assert_eq!((w, h), (900 + 250, 450 + 110));
        let still = count(&px, viridis(0.0)) as f64;
        let fast = count(&px, viridis(1.0)) as f64;
        let grey = count(&px, LAND) as f64;
        // Areas: 400 still cells, 300 fast water cells (arrows and the track cover a
        // few), 100 land cells.
        assert!(still > 50_000.0, "{still} still pixels");
        assert!((grey / still - 0.25).abs() < 0.03, "land/still = {}", grey / still);
        assert!((0.6..0.78).contains(&(fast / still)), "fast/still = {}", fast / still);
    }

    #[test]
    fn rmse_figure_draws_every_series_in_its_own_colour() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.png");
        let series = vec![
            ("a".to_string(), vec![(0.0, 0.5), (60.0, 0.3), (120.0, 0.2)]),
            ("b".to_string(), vec![(0.0, 0.4), (60.0, 0.35), (120.0, 0.1)]),
        ];
        rmse_png(&p, "test", &series).unwrap();
        let (w, h, px) = decode(&p);
        assert_eq!((w, h), (1000, 650));
        let series_colour = |n: usize| {
            let c = Palette99::pick(n).to_rgba();
            RGBColor(c.0, c.1, c.2)
        };
        for n in 0..2 {
            let c = count(&px, series_colour(n));
            assert!(c > 500, "series {n}: {c} pixels");
        }
        assert_eq!(count(&px, series_colour(2)), 0, "no third series");
    }
}

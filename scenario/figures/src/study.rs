//! A study's figures: RMSE against time per strategy with its regression band (the
//! paper's Figure 5), final RMSE per strategy as box plots (Figure 6), and a comms study's
//! measures against a swept link parameter.

use std::path::Path;

use plotters::prelude::*;

use crate::{FigureError, draw_err, legend, register_font, rmse_chart, xy_chart};

/// One strategy's RMSE points (min, m/s) and its regression line with a band: (min, fit,
/// low, high).
pub struct BandSeries {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub band: Vec<(f64, f64, f64, f64)>,
}

/// RMSE against mission time: every update of every run as faint dots, and per strategy
/// the first-order regression with its 95 % band.
pub fn rmse_bands_png(path: &Path, title: &str, series: &[BandSeries]) -> Result<(), FigureError> {
    register_font();
    let root = BitMapBackend::new(path, (1100, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let t_max = series
        .iter()
        .flat_map(|s| s.band.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    let r_max = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1).chain(s.band.iter().map(|b| b.3)))
        .fold(0.01, f64::max)
        * 1.05;
    let mut chart = rmse_chart(&root, path, title, t_max, r_max)?;
    draw_bands(&mut chart, path, series, t_max, false)?;
    legend(&mut chart, path, Some(SeriesLabelPosition::UpperRight))?;
    root.present().map_err(|e| draw_err(path, e))
}

/// Each series' points as faint dots (those up to `x_max`), its band, and its line, labelled;
/// with `markers` a dot at each of the line's points too (for a few discrete x).
fn draw_bands(
    chart: &mut crate::XyChart<'_, '_>,
    path: &Path,
    series: &[BandSeries],
    x_max: f64,
    markers: bool,
) -> Result<(), FigureError> {
    for (n, s) in series.iter().enumerate() {
        let colour = Palette99::pick(n).to_rgba();
        chart
            .draw_series(
                s.points
                    .iter()
                    .filter(|p| p.0 <= x_max)
                    .map(|&p| Circle::new(p, if markers { 3 } else { 1 }, colour.mix(0.25).filled())),
            )
            .map_err(|e| draw_err(path, e))?;
        let mut poly: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
        poly.extend(s.band.iter().rev().map(|b| (b.0, b.3)));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, colour.mix(0.2).filled())))
            .map_err(|e| draw_err(path, e))?;
        chart
            .draw_series(LineSeries::new(
                s.band.iter().map(|b| (b.0, b.1)),
                colour.stroke_width(3),
            ))
            .map_err(|e| draw_err(path, e))?
            .label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3)));
        if markers {
            chart
                .draw_series(s.band.iter().map(|b| Circle::new((b.0, b.1), 5, colour.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    Ok(())
}

/// One panel of a sweep figure: a measure against a swept parameter, per series its
/// per-run values (dots) and its mean with a band at each swept value.
pub struct SweepPanel {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub series: Vec<BandSeries>,
}

/// Panels side by side under one title (a comms study's RMSE at 30 and 120 min and samples
/// lost against one swept link parameter).
pub fn sweep_png(path: &Path, title: &str, panels: &[SweepPanel]) -> Result<(), FigureError> {
    register_font();
    let width = 620 * panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (width, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(|e| draw_err(path, e))?;
    for (area, p) in root.split_evenly((1, panels.len().max(1))).iter().zip(panels) {
        let xs = p.series.iter().flat_map(|s| s.band.iter().map(|b| b.0));
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        let (x0, x1) = if x0.is_finite() { (x0, x1) } else { (0.0, 1.0) };
        let pad = if x1 > x0 {
            (x1 - x0) * 0.05
        } else {
            x0.abs().max(1.0) * 0.5
        };
        // The values' own span, not from 0: RMSEs of a sweep differ by a few percent.
        let ys = p
            .series
            .iter()
            .flat_map(|s| {
                s.points
                    .iter()
                    .map(|q| q.1)
                    .chain(s.band.iter().flat_map(|b| [b.2, b.3]))
            })
            .filter(|y| y.is_finite());
        let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
        let (y0, y1) = if y0.is_finite() { (y0, y1) } else { (0.0, 1.0) };
        let margin = ((y1 - y0) * 0.15).max(y1.abs() * 0.02).max(1e-6);
        let mut chart = xy_chart(
            area,
            path,
            &p.title,
            50,
            (x0 - pad)..(x1 + pad),
            (y0 - margin).max(0.0)..(y1 + margin * 2.5),
        )?;
        chart
            .configure_mesh()
            .x_desc(p.x_desc.as_str())
            .y_desc(p.y_desc.as_str())
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| draw_err(path, e))?;
        draw_bands(&mut chart, path, &p.series, f64::INFINITY, true)?;
        legend(&mut chart, path, Some(SeriesLabelPosition::UpperLeft))?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let x = (sorted.len() - 1) as f64 * q;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

/// Box plots, one per group: the box from the first to the third quartile with the
/// median, whiskers to the furthest value within 1.5 IQR, and every value beyond as a dot.
pub fn boxplot_png(path: &Path, title: &str, y_desc: &str, groups: &[(String, Vec<f64>)]) -> Result<(), FigureError> {
    register_font();
    let root = BitMapBackend::new(path, (1100, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let y_max = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.01, f64::max)
        * 1.1;
    let n = groups.len().max(1) as f64;
    let mut chart = xy_chart(&root, path, title, 70, 0.0..n, 0.0..y_max)?;
    let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups.len() * 2 + 1)
        .x_label_formatter(&|x| {
            let k = x.floor() as usize;
            if (x - k as f64 - 0.5).abs() < 0.26 {
                names.get(k).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_desc)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| draw_err(path, e))?;
    for (k, (_, values)) in groups.iter().enumerate() {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let colour = Palette99::pick(k).to_rgba();
        let (q1, med, q3) = (quantile(&v, 0.25), quantile(&v, 0.5), quantile(&v, 0.75));
        let iqr = q3 - q1;
        let lo = v.iter().copied().find(|&x| x >= q1 - 1.5 * iqr).unwrap_or(q1);
        let hi = v.iter().rev().copied().find(|&x| x <= q3 + 1.5 * iqr).unwrap_or(q3);
        let x = k as f64;
        chart
            .draw_series([
                Rectangle::new([(x + 0.25, q1), (x + 0.75, q3)], colour.mix(0.35).filled()),
                Rectangle::new([(x + 0.25, q1), (x + 0.75, q3)], colour.stroke_width(2)),
            ])
            .map_err(|e| draw_err(path, e))?;
        chart
            .draw_series([
                PathElement::new(vec![(x + 0.25, med), (x + 0.75, med)], BLACK.stroke_width(3)),
                PathElement::new(vec![(x + 0.5, q3), (x + 0.5, hi)], colour.stroke_width(2)),
                PathElement::new(vec![(x + 0.5, q1), (x + 0.5, lo)], colour.stroke_width(2)),
                PathElement::new(vec![(x + 0.4, hi), (x + 0.6, hi)], colour.stroke_width(2)),
                PathElement::new(vec![(x + 0.4, lo), (x + 0.6, lo)], colour.stroke_width(2)),
            ])
            .map_err(|e| draw_err(path, e))?;
        chart
            .draw_series(
                v.iter()
                    .filter(|&&y| y < lo || y > hi)
                    .map(|&y| Circle::new((x + 0.5, y), 3, colour.filled())),
            )
            .map_err(|e| draw_err(path, e))?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

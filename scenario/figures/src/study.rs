//! A study's figures: RMSE against time per strategy with its regression band (the
//! paper's Figure 5), and final RMSE per strategy as box plots (Figure 6).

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
    for (n, s) in series.iter().enumerate() {
        let colour = Palette99::pick(n).to_rgba();
        chart
            .draw_series(
                s.points
                    .iter()
                    .filter(|p| p.0 <= t_max)
                    .map(|&p| Circle::new(p, 1, colour.mix(0.25).filled())),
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
    }
    legend(&mut chart, path, Some(SeriesLabelPosition::UpperRight))?;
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

//! The charts that are not the report's figures: Monte Carlo arrival curves and histograms
//! (`swarm mc`, `swarm study`) and the latency CDF (`swarm run --profile`). They take plain
//! series, so the modules that compute them need no plotting code.

use std::path::Path;

use plotters::prelude::*;

pub type ChartResult = Result<(), Box<dyn std::error::Error>>;

/// One line per condition, in this order of colours (matplotlib's "tab10").
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A mean curve with its confidence band: points `[t, mean, low, high]`.
pub struct Band<'a> {
    pub label: String,
    pub points: &'a [[f64; 4]],
}

/// One panel of a histogram: `counts[v]` runs ended with value `v`.
pub struct Histogram {
    pub title: String,
    pub counts: Vec<u32>,
}

/// The line sample shown in a legend.
fn legend_line(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
}

/// The legend box every chart here uses.
fn draw_legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    c: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
) -> ChartResult
where
    DB::ErrorType: 'static,
{
    c.configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}

/// `arrival_curves.png`: mean arrival count over time with its 95 % band, one colour per
/// condition; `agents` is the top of the y axis.
pub fn arrival_curves(path: &Path, bands: &[Band<'_>], agents: f64) -> ChartResult {
    super::draw_png(path, (1000, 650), |root| {
        let t_max = bands.iter().filter_map(|b| b.points.last().map(|p| p[0])).fold(1.0, f64::max);
        let mut c = ChartBuilder::on(&root)
            .caption("Mean number of MRVs at the target, 95 % confidence band", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, 0.0..agents.max(1.0) * 1.05)?;
        c.configure_mesh().x_desc("time (s)").y_desc("MRVs within the arrival radius").draw()?;
        for (k, b) in bands.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let band: Vec<(f64, f64)> =
                b.points.iter().map(|p| (p[0], p[3])).chain(b.points.iter().rev().map(|p| (p[0], p[2]))).collect();
            c.draw_series([Polygon::new(band, color.mix(0.2).filled())])?;
            c.draw_series(LineSeries::new(b.points.iter().map(|p| (p[0], p[1])), color.stroke_width(2)))?
                .label(b.label.clone())
                .legend(legend_line(color));
        }
        draw_legend(&mut c)?;
        root.present()?;
        Ok(())
    })
}

/// One panel of a degradation figure: a variable's values on x, and per arm (cooperation, none,
/// …) the mean arrivals with their 95 % interval, points `[x, mean, low, high]`.
pub struct Degradation<'a> {
    pub variable: String,
    pub arms: Vec<Band<'a>>,
}

/// `study/robustness.png`: arrivals against each variable, one panel per variable, three to a
/// row, one colour per arm; `agents` is the top of the y axes.
pub fn degradation(path: &Path, panels: &[Degradation<'_>], agents: f64) -> ChartResult {
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    super::draw_png(path, (420 * cols as u32, 320 * rows as u32), |root| {
        for (area, p) in root.split_evenly((rows, cols)).iter().zip(panels) {
            let xs = || p.arms.iter().flat_map(|a| a.points.iter().map(|q| q[0]));
            let (lo, hi) = (xs().fold(f64::INFINITY, f64::min), xs().fold(f64::NEG_INFINITY, f64::max));
            let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) };
            let mut c = ChartBuilder::on(area)
                .caption(&p.variable, ("sans-serif", 14))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(36)
                .build_cartesian_2d(lo..hi, 0.0..agents.max(1.0) * 1.05)?;
            c.configure_mesh().y_desc("arrived").light_line_style(WHITE).draw()?;
            for (k, b) in p.arms.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                for q in b.points {
                    c.draw_series([PathElement::new(vec![(q[0], q[2]), (q[0], q[3])], color.stroke_width(2))])?;
                }
                c.draw_series(LineSeries::new(b.points.iter().map(|q| (q[0], q[1])), color.stroke_width(2)))?
                    .label(b.label.clone())
                    .legend(legend_line(color));
                c.draw_series(b.points.iter().map(|q| Circle::new((q[0], q[1]), 3, color.filled())))?;
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerLeft)
                .label_font(("sans-serif", 11))
                .draw()?;
        }
        root.present()?;
        Ok(())
    })
}

/// `arrivals_hist.png`: one histogram panel per condition, three to a row.
pub fn histograms(path: &Path, panels: &[Histogram], x_desc: &str) -> ChartResult {
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    super::draw_png(path, (360 * cols as u32, 260 * rows as u32), |root| {
        for (k, (area, h)) in root.split_evenly((rows, cols)).iter().zip(panels).enumerate() {
            let n_max = h.counts.len().saturating_sub(1) as u32;
            let top = h.counts.iter().copied().max().unwrap_or(1).max(1);
            let mut c = ChartBuilder::on(area)
                .caption(&h.title, ("sans-serif", 13))
                .margin(6)
                .x_label_area_size(28)
                .y_label_area_size(36)
                .build_cartesian_2d(0u32..n_max + 1, 0u32..top + top / 5 + 1)?;
            c.configure_mesh().x_desc(x_desc).y_desc("runs").light_line_style(WHITE).draw()?;
            let color = PALETTE[k % PALETTE.len()];
            c.draw_series(
                h.counts
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0)
                    .map(|(v, n)| Rectangle::new([(v as u32, 0), (v as u32 + 1, *n)], color.filled())),
            )?;
        }
        root.present()?;
        Ok(())
    })
}

/// `latency.png`: the cumulative distribution of each stage's latency, points `(µs, fraction)`.
pub fn latency_cdf(path: &Path, stages: &[(&str, Vec<(f64, f64)>)]) -> ChartResult {
    super::draw_png(path, (900, 600), |root| {
        let max = stages.iter().filter_map(|(_, pts)| pts.last().map(|p| p.0)).fold(10.0, f64::max);
        let mut c = ChartBuilder::on(&root)
            .caption("Latency CDF per stage", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((0.1f64..max * 1.2).log_scale(), 0.0f64..1.0)?;
        c.configure_mesh().x_desc("latency (µs, log scale)").y_desc("fraction ≤ x").draw()?;
        let colors = [BLUE, RED, GREEN, BLACK, MAGENTA, CYAN];
        for (k, (name, pts)) in stages.iter().enumerate() {
            if pts.is_empty() {
                continue;
            }
            let color = colors[k % colors.len()];
            c.draw_series(LineSeries::new(pts.iter().map(|&(v, f)| (v.max(0.1), f)), color.stroke_width(2)))?
                .label(*name)
                .legend(legend_line(color));
        }
        draw_legend(&mut c)?;
        root.present()?;
        Ok(())
    })
}

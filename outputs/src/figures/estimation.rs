//! Figs. 2–4: estimation errors with the measurement noise behind them, and the states.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use model::wrap_angle;

use super::{DrawResult, Loaded, boxed};

const NOISE: RGBColor = RGBColor(185, 185, 185);

struct Panel<'a> {
    title: &'a str,
    y_label: &'a str,
    error: Vec<(f64, f64)>,
    noise: Vec<(f64, f64)>,
}

fn span(values: impl Iterator<Item = f64>, floor: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-floor, floor);
    }
    let pad = ((hi - lo) * 0.05).max(floor);
    (lo - pad, hi + pad)
}

/// Stacked panels of error over time; the y range is set by the noise (or the late error) so
/// the initial transient does not flatten the filtering, and the transient is clipped.
fn stacked(path: &Path, caption: &str, panels: &[Panel<'_>], t_end: f64) -> DrawResult {
    super::draw_png(path, (900, 300 * panels.len() as u32), |root| {
        let root = root.titled(caption, ("sans-serif", 22))?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, p) in areas.iter().zip(panels) {
            let settle = t_end * 0.1;
            let late = p.error.iter().filter(|(t, _)| *t > settle).map(|(_, e)| *e);
            let (lo, hi) = span(p.noise.iter().map(|(_, e)| *e).chain(late), 1e-6);
            let mut chart = ChartBuilder::on(area)
                .caption(p.title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t_end, lo..hi)?;
            chart.configure_mesh().x_desc("time (s)").y_desc(p.y_label).light_line_style(WHITE).draw()?;
            chart.draw_series(p.noise.iter().map(|&(t, e)| Circle::new((t, e), 1, NOISE.filled())))?;
            let clipped = p.error.iter().map(|&(t, e)| (t, e.clamp(lo, hi)));
            chart.draw_series(LineSeries::new(clipped, BLACK.stroke_width(1)))?;
        }
        root.present()?;
        Ok(())
    })
}

/// The first MRV of the run over time (Figs. 2–4 are single-MRV runs).
fn mrv0(run: &Loaded) -> impl Iterator<Item = (f64, &recording::MrvFrame)> {
    run.frames.iter().filter_map(|f| f.mrvs.first().map(|m| (f.time, m)))
}

/// Fig. 2: errors of x, y and θ with the full-state fix noise behind them.
pub fn fig2(run: &Loaded, path: &Path) -> Result<()> {
    let t_end = run.scenario.duration;
    let mut panels = Vec::new();
    for (k, (title, unit)) in [
        ("x estimation error", "error (m)"),
        ("y estimation error", "error (m)"),
        ("θ estimation error", "error (rad)"),
    ]
    .into_iter()
    .enumerate()
    {
        let error = mrv0(run)
            .map(|(t, m)| {
                let e = m.estimate[k] - m.truth[k];
                (t, if k == 2 { wrap_angle(e) } else { e })
            })
            .collect();
        let noise = mrv0(run)
            .filter(|(_, m)| m.fix_flags & if k == 2 { 1 } else { 2 } != 0)
            .map(|(t, m)| (t, f64::from(m.fix_error[k])))
            .collect();
        panels.push(Panel { title, y_label: unit, error, noise });
    }
    stacked(path, "Fig. 2  State estimator noise filtering (full-state fixes)", &panels, t_end).map_err(boxed)
}

/// Fig. 3: errors of the range r, the relative heading φ and the heading θ, with the range
/// and compass noise behind them.
pub fn fig3(run: &Loaded, path: &Path) -> Result<()> {
    let t_end = run.scenario.duration;
    let errs: Vec<(f64, [f64; 5])> =
        mrv0(run).map(|(t, m)| (t, crate::analysis::estimation::errors(&m.truth, &m.estimate))).collect();
    let range_noise =
        mrv0(run).filter(|(_, m)| m.fix_flags & 4 != 0).map(|(t, m)| (t, f64::from(m.fix_error[0]))).collect();
    let compass_noise =
        mrv0(run).filter(|(_, m)| m.fix_flags & 1 != 0).map(|(t, m)| (t, f64::from(m.fix_error[2]))).collect();
    let panels = [
        Panel {
            title: "range estimation error",
            y_label: "error (m)",
            error: errs.iter().map(|(t, e)| (*t, e[3])).collect(),
            noise: range_noise,
        },
        Panel {
            title: "relative heading estimation error",
            y_label: "error (rad)",
            error: errs.iter().map(|(t, e)| (*t, e[4])).collect(),
            noise: Vec::new(),
        },
        Panel {
            title: "heading estimation error",
            y_label: "error (rad)",
            error: errs.iter().map(|(t, e)| (*t, e[2])).collect(),
            noise: compass_noise,
        },
    ];
    stacked(path, "Fig. 3  Partial state measurement (range + compass)", &panels, t_end).map_err(boxed)
}

/// Fig. 4: the MRV's path and states during the manoeuvre (truth black, estimate grey).
pub fn fig4(run: &Loaded, path: &Path) -> Result<()> {
    draw_fig4(run, path).map_err(boxed)
}

fn draw_fig4(run: &Loaded, path: &Path) -> DrawResult {
    super::draw_png(path, (1000, 800), |root| {
        let root = root.titled("Fig. 4  MRV states during the manoeuvre", ("sans-serif", 22))?;
        let areas = root.split_evenly((2, 2));
        let t_end = run.scenario.duration;
        let truth: Vec<(f64, [f64; 3])> = mrv0(run).map(|(t, m)| (t, m.truth)).collect();
        let est: Vec<(f64, [f64; 3])> = mrv0(run).map(|(t, m)| (t, m.estimate)).collect();
        // Path, equal scales.
        {
            let (xl, xh) = span(truth.iter().map(|(_, p)| p[0]).chain([0.0]), 1.0);
            let (yl, yh) = span(truth.iter().map(|(_, p)| p[1]).chain([0.0]), 1.0);
            let half = ((xh - xl).max(yh - yl)) / 2.0;
            let (cx, cy) = ((xh + xl) / 2.0, (yh + yl) / 2.0);
            let mut c = ChartBuilder::on(&areas[0])
                .caption("path (target at the origin)", ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))?;
            c.configure_mesh().x_desc("x (m)").y_desc("y (m)").light_line_style(WHITE).draw()?;
            c.draw_series(LineSeries::new(est.iter().map(|(_, p)| (p[0], p[1])), NOISE.stroke_width(2)))?;
            c.draw_series(LineSeries::new(truth.iter().map(|(_, p)| (p[0], p[1])), BLACK))?;
            c.draw_series([Cross::new((0.0, 0.0), 6, RED.stroke_width(2))])?;
        }
        for (k, (area, label)) in areas[1..].iter().zip(["x (m)", "y (m)", "θ (rad)"]).enumerate() {
            let (lo, hi) = span(
                truth.iter().map(|(_, p)| p[k]).chain(est.iter().filter(|(t, _)| *t > t_end * 0.1).map(|(_, p)| p[k])),
                1e-3,
            );
            let mut c = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_end, lo..hi)?;
            c.configure_mesh().x_desc("time (s)").y_desc(label).light_line_style(WHITE).draw()?;
            c.draw_series(LineSeries::new(est.iter().map(|(t, p)| (*t, p[k].clamp(lo, hi))), NOISE.stroke_width(2)))?;
            c.draw_series(LineSeries::new(truth.iter().map(|(t, p)| (*t, p[k])), BLACK))?;
        }
        root.present()?;
        Ok(())
    })
}

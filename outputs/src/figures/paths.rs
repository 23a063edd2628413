//! Figs. 8, 10 and 11: paths and final positions.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use ipc::Mode;

use super::{DrawResult, Loaded, boxed};

const LIGHT: RGBColor = RGBColor(120, 170, 230);
const FAINT: RGBColor = RGBColor(200, 200, 200);

fn ever_arrived(run: &Loaded) -> Vec<bool> {
    let r2 = run.scenario.arrival.radius.powi(2);
    let n = run.header.mrvs as usize;
    let mut out = vec![false; n];
    for f in &run.frames {
        for (i, m) in f.mrvs.iter().enumerate() {
            if !run.header.parked[i] && m.truth[0].powi(2) + m.truth[1].powi(2) < r2 {
                out[i] = true;
            }
        }
    }
    out
}

fn path_of(run: &Loaded, i: usize) -> Vec<(f64, f64)> {
    run.frames.iter().map(|f| (f.mrvs[i].truth[0], f.mrvs[i].truth[1])).collect()
}

fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=96).map(|k| k as f64 / 96.0 * std::f64::consts::TAU).map(|a| (c.0 + r * a.cos(), c.1 + r * a.sin())).collect()
}

/// A square window around all paths and `extra` points (equal axis scales, as in the report).
fn window(run: &Loaded, extra: &[(f64, f64)]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let points = run.frames.iter().flat_map(|f| f.mrvs.iter().map(|m| (m.truth[0], m.truth[1])));
    for (x, y) in points.chain(extra.iter().copied()) {
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    }
    let half = ((hi[0] - lo[0]).max(hi[1] - lo[1]) * 0.55).max(1.0);
    let (cx, cy) = ((hi[0] + lo[0]) / 2.0, (hi[1] + lo[1]) / 2.0);
    ((cx - half)..(cx + half), (cy - half)..(cy + half))
}

pub fn draw(name: &str, with: &Loaded, without: Option<&Loaded>, path: &Path) -> Result<()> {
    match name {
        "fig8" => fig8(with, without, path),
        "fig10" => fig10(with, without, path),
        _ => fig11(with, path),
    }
    .map_err(boxed)
}

/// Fig. 8: the moving MRV's path with repulsion (black) and without (light), the parked MRV
/// with its body and its repulsive zone.
fn fig8(with: &Loaded, without: Option<&Loaded>, path: &Path) -> DrawResult {
    super::draw_png(path, (800, 800), |root| {
        let (xr, yr) = window(with, &[(0.0, 0.0)]);
        let mut c = ChartBuilder::on(&root)
            .caption("Fig. 8  Target convergence and obstacle avoidance", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh().x_desc("x (m)").y_desc("y (m)").light_line_style(WHITE).draw()?;
        let rb = with.scenario.vehicle.body_radius;
        let r0 = with.scenario.control.r0;
        if let Some(f) = with.frames.first() {
            for (i, m) in f.mrvs.iter().enumerate().filter(|(i, _)| with.header.parked[*i]) {
                let centre = (m.truth[0], m.truth[1]);
                c.draw_series(LineSeries::new(circle(centre, rb + r0), FAINT.stroke_width(1)))?;
                c.draw_series(LineSeries::new(circle(centre, rb), BLACK.stroke_width(2)))?
                    .label(format!("parked MRV {i} (r_b, r_b + r_0)"))
                    .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
            }
        }
        let movers: Vec<usize> = (0..with.header.mrvs as usize).filter(|i| !with.header.parked[*i]).collect();
        if let Some(w) = without {
            for &i in &movers {
                c.draw_series(LineSeries::new(path_of(w, i), LIGHT.stroke_width(2)))?
                    .label(w.header.variant.clone().unwrap_or_else(|| "second".into()))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], LIGHT.stroke_width(2)));
            }
        }
        for &i in &movers {
            c.draw_series(LineSeries::new(path_of(with, i), BLACK.stroke_width(2)))?
                .label(with.header.variant.clone().unwrap_or_else(|| "path".into()))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        }
        c.draw_series([Cross::new((0.0, 0.0), 8, RED.stroke_width(2))])?;
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).draw()?;
        root.present()?;
        Ok(())
    })
}

/// Fig. 10: the swarm's paths. Black: arrived without cooperation too; light: arrived only with
/// cooperation; faint: never arrived. Dashed: target sensing range; solid: arrival radius.
fn fig10(with: &Loaded, without: Option<&Loaded>, path: &Path) -> DrawResult {
    super::draw_png(path, (900, 900), |root| {
        let (xr, yr) = window(with, &[]);
        let title = if without.is_some() { "Fig. 10  MRV cooperation" } else { "Fig. 10  MRV paths" };
        let mut c = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh().x_desc("x").y_desc("y").light_line_style(WHITE).draw()?;
        let s = &with.scenario;
        c.draw_series(DashedLineSeries::new(circle((0.0, 0.0), s.sensing.target_range), 6, 6, FAINT.stroke_width(1)))?;
        c.draw_series(LineSeries::new(circle((0.0, 0.0), s.arrival.radius), FAINT.stroke_width(1)))?;
        let a_with = ever_arrived(with);
        let a_without = without.map(ever_arrived);
        let n = with.header.mrvs as usize;
        let class = |i: usize| -> u8 {
            match (a_with[i], a_without.as_ref().map(|v| v[i])) {
                (true, Some(false)) => 1, // only with cooperation
                (true, _) => 0,
                (false, _) => 2,
            }
        };
        let labels = if without.is_some() {
            ["arrived on its own", "arrived only with cooperation", "did not arrive"]
        } else {
            ["arrived", "arrived", "did not arrive"]
        };
        let mut labelled = [false; 3];
        for pass in [2u8, 1, 0] {
            for i in (0..n).filter(|&i| class(i) == pass) {
                let style = match pass {
                    0 => BLACK.stroke_width(2),
                    1 => LIGHT.stroke_width(2),
                    _ => FAINT.stroke_width(1),
                };
                let series = c.draw_series(LineSeries::new(path_of(with, i), style))?;
                if !labelled[pass as usize] {
                    labelled[pass as usize] = true;
                    series
                        .label(labels[pass as usize])
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                }
                if let Some(f) = with.frames.first() {
                    c.draw_series([Circle::new((f.mrvs[i].truth[0], f.mrvs[i].truth[1]), 2, style.color.filled())])?;
                }
            }
        }
        c.draw_series([Cross::new((0.0, 0.0), 8, RED.stroke_width(2))])?;
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).draw()?;
        root.present()?;
        Ok(())
    })
}

/// Search paths (`control.search`, beyond the report): every MRV's path, each step coloured by
/// what its controller did then: searching, following a beacon, seeing the target, blind.
pub fn search(run: &Loaded, path: &Path) -> Result<()> {
    search_paths(run, path).map_err(boxed)
}

fn search_paths(run: &Loaded, path: &Path) -> DrawResult {
    super::draw_png(path, (900, 900), |root| {
        let (xr, yr) = window(run, &[]);
        let s = &run.scenario;
        let pattern = format!("{:?}", s.control.search).to_lowercase();
        let mut c = ChartBuilder::on(&root)
            .caption(format!("Search paths (control.search = {pattern})"), ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(xr, yr)?;
        c.configure_mesh().x_desc("x").y_desc("y").light_line_style(WHITE).draw()?;
        c.draw_series(DashedLineSeries::new(circle((0.0, 0.0), s.sensing.target_range), 6, 6, FAINT.stroke_width(1)))?;
        c.draw_series(LineSeries::new(circle((0.0, 0.0), s.arrival.radius), FAINT.stroke_width(1)))?;
        // Four classes, each in the colour of its first mode (the one mode table,
        // `recording::modes`); standing MRVs in the parked grey.
        let of = |m: Mode| {
            let [r, g, b] = recording::modes::mode_rgb(m as u8);
            RGBColor(r, g, b)
        };
        let values = |m: &[Mode]| m.iter().map(|&m| m as u8).collect::<Vec<u8>>();
        let mut classes: Vec<(String, RGBColor, Vec<u8>)> = vec![
            ("searching".into(), of(Mode::Searching), values(&[Mode::Searching])),
            ("follows a beacon".into(), of(Mode::FollowsBeacon), values(&[Mode::FollowsBeacon])),
            ("sees the target".into(), of(Mode::SeesTarget), values(&[Mode::SeesTarget, Mode::Stopped])),
            (
                "blind, still".into(),
                of(Mode::Parked),
                values(&[Mode::Blind, Mode::Frozen, Mode::Parked, Mode::Prescribed]),
            ),
        ];
        // The agents' own modes, each a class of its own in its own colour, by its name.
        for k in 0..ipc::MAX_DECLARED_MODES as u8 {
            let value = ipc::FIRST_DECLARED_MODE + k;
            let mut names: Vec<&str> =
                run.declarations.mrvs.iter().flatten().filter_map(|d| d.mode_name(value)).collect();
            names.dedup();
            if !names.is_empty() {
                let [r, g, b] = recording::modes::mode_rgb(value);
                classes.push((names.join(" / "), RGBColor(r, g, b), vec![value]));
            }
        }
        let n = run.header.mrvs as usize;
        for (label, colour, modes) in classes {
            let style = colour.stroke_width(2);
            let mut labelled = false;
            for i in 0..n {
                // Runs of consecutive frames in one of these modes, each drawn as one line.
                let mut seg: Vec<(f64, f64)> = Vec::new();
                let mut flush = |seg: &mut Vec<(f64, f64)>, c: &mut ChartContext<_, _>| -> DrawResult {
                    if seg.len() > 1 {
                        let series = c.draw_series(LineSeries::new(seg.drain(..), style))?;
                        if !labelled {
                            labelled = true;
                            series
                                .label(label.as_str())
                                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                        }
                    }
                    seg.clear();
                    Ok(())
                };
                for (k, f) in run.frames.iter().enumerate() {
                    let m = &f.mrvs[i];
                    let here = (m.truth[0], m.truth[1]);
                    if modes.contains(&m.mode) {
                        if seg.is_empty() && k > 0 {
                            let p = &run.frames[k - 1].mrvs[i].truth;
                            seg.push((p[0], p[1]));
                        }
                        seg.push(here);
                    } else {
                        flush(&mut seg, &mut c)?;
                    }
                }
                flush(&mut seg, &mut c)?;
            }
        }
        if let Some(f) = run.frames.first() {
            c.draw_series(f.mrvs.iter().map(|m| Circle::new((m.truth[0], m.truth[1]), 2, BLACK.filled())))?;
        }
        c.draw_series([Cross::new((0.0, 0.0), 8, RED.stroke_width(2))])?;
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).draw()?;
        root.present()?;
        Ok(())
    })
}

/// Fig. 11: final positions near the target (bodies of radius r_b), frozen MRVs outlined.
fn fig11(run: &Loaded, path: &Path) -> DrawResult {
    super::draw_png(path, (800, 800), |root| {
        let Some(last) = run.frames.last() else { return Ok(()) };
        let s = &run.scenario;
        let reach = s.arrival.radius * 1.5;
        let mut c = ChartBuilder::on(&root)
            .caption(format!("Fig. 11  Final positions around the target (t = {:.0} s)", last.time), ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(-reach..reach, -reach..reach)?;
        c.configure_mesh().x_desc("x").y_desc("y").light_line_style(WHITE).draw()?;
        c.draw_series(LineSeries::new(circle((0.0, 0.0), s.arrival.radius), FAINT.stroke_width(1)))?;
        let rb = s.vehicle.body_radius.max(0.2);
        for m in &last.mrvs {
            let (x, y) = (m.truth[0], m.truth[1]);
            if x.abs() > reach || y.abs() > reach {
                continue;
            }
            let frozen = m.mode == Mode::Frozen as u8 || m.mode == Mode::Parked as u8;
            let body = circle((x, y), rb);
            if frozen {
                c.draw_series(LineSeries::new(body, RED.stroke_width(2)))?;
            } else {
                c.draw_series([Polygon::new(body, BLACK.mix(0.85).filled())])?;
            }
            let (s_, c_) = m.truth[2].sin_cos();
            c.draw_series(LineSeries::new([(x, y), (x + 1.8 * rb * c_, y + 1.8 * rb * s_)], BLACK.stroke_width(1)))?;
        }
        c.draw_series([Cross::new((0.0, 0.0), 8, RED.stroke_width(2))])?;
        root.present()?;
        Ok(())
    })
}

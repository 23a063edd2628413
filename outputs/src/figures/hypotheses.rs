//! `hypotheses.png` (beyond the report): what a Gaussian-sum estimator (`estimator.kind = "gsf"`)
//! did, frame by frame — the share of MRVs whose steering estimate is nearer the mirror image of
//! their position through the target than the position itself (the EKF's failure under range +
//! compass), and how many bearing hypotheses the MRVs kept. Drawn for such runs, or when named in
//! `output.figures`.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use super::{DrawResult, Loaded, boxed};
use recording::Frame;

/// MRVs nearer than this to the target are not counted: there `p` and `−p` are within the
/// estimate's own error of each other.
pub const MIRROR_MIN_RANGE: f64 = 5.0;

/// `(mirrored, counted)` in one frame: MRVs farther than [`MIRROR_MIN_RANGE`] from the target,
/// and those among them whose estimate is nearer `−p` than `p`.
pub fn mirrored(f: &Frame, parked: &[bool]) -> (usize, usize) {
    let (mut m, mut n) = (0, 0);
    for (i, r) in f.mrvs.iter().enumerate() {
        let (p, e) = (r.truth, r.estimate);
        if parked.get(i).copied().unwrap_or(false) || p[0].hypot(p[1]) <= MIRROR_MIN_RANGE {
            continue;
        }
        n += 1;
        m += usize::from((e[0] + p[0]).hypot(e[1] + p[1]) < (e[0] - p[0]).hypot(e[1] - p[1]));
    }
    (m, n)
}

pub fn hypotheses(run: &Loaded, path: &Path) -> Result<()> {
    draw(run, path).map_err(boxed)
}

fn draw(run: &Loaded, path: &Path) -> DrawResult {
    let n_mrv = run.header.mrvs as usize;
    let active = run.header.parked.iter().filter(|p| !**p).count().max(1);
    let series: Vec<(f64, f64, f64, usize)> = run
        .frames
        .iter()
        .map(|f| {
            let (m, n) = mirrored(f, &run.header.parked);
            let mut per = vec![0usize; n_mrv];
            for h in &f.hypotheses {
                if let Some(c) = per.get_mut(h.mrv as usize) {
                    *c += 1;
                }
            }
            let share = if n > 0 { 100.0 * m as f64 / n as f64 } else { 0.0 };
            (f.time, share, f.hypotheses.len() as f64 / active as f64, per.into_iter().max().unwrap_or(0))
        })
        .collect();
    let t_end = series.last().map_or(1.0, |p| p.0).max(1e-9);
    let h_max = series.iter().map(|p| p.3).max().unwrap_or(1).max(1) as f64;

    super::draw_png(path, (900, 700), |root| {
        let (top, bottom) = root.split_vertically(350);
        let s = &run.scenario;
        let mut c = ChartBuilder::on(&top)
            .caption(
                format!(
                    "Estimates nearer the mirror image (estimator.kind = {}, measurement = {})",
                    format!("{:?}", s.estimator.kind).to_lowercase(),
                    format!("{:?}", s.measurement).to_lowercase()
                ),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..100.0)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc(format!("% of MRVs beyond {MIRROR_MIN_RANGE} m"))
            .light_line_style(WHITE)
            .draw()?;
        c.draw_series(LineSeries::new(series.iter().map(|p| (p.0, p.1)), RGBColor(215, 25, 28).stroke_width(2)))?;

        let mut c = ChartBuilder::on(&bottom)
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..h_max * 1.1)?;
        c.configure_mesh().x_desc("t (s)").y_desc("hypotheses per MRV (recorded)").light_line_style(WHITE).draw()?;
        let mean = RGBColor(230, 97, 1).stroke_width(2);
        c.draw_series(LineSeries::new(series.iter().map(|p| (p.0, p.2)), mean))?
            .label("mean")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], mean));
        let most = RGBColor(123, 50, 148).stroke_width(1);
        c.draw_series(LineSeries::new(series.iter().map(|p| (p.0, p.3 as f64)), most))?
            .label("most")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], most));
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).draw()?;
        root.present()?;
        Ok(())
    })
}

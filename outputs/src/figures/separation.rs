//! `separation.png` (beyond the report): how close the bodies came, frame by frame — the
//! smallest centre distance between any two MRVs against the contact distance `2·r_b`, and the
//! number of pairs touching. Drawn for runs with `control.safety` or `control.repulsion_model`
//! changed, or when named in `output.figures`.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use model::Pose;
use model::scenario::Safety;
use world::RangeGate;

use super::{DrawResult, Loaded, boxed};

/// Smallest centre distance between two MRVs and the number of pairs closer than `contact`,
/// in one frame. Above 400 MRVs the pairs are found with the world's grid (`world::RangeGate`,
/// cells of `contact`), and the smallest distance is then only known when it is below
/// `contact` (infinite otherwise, and left out of the figure).
pub fn closest_and_touching(poses: &[Pose], contact: f64) -> (f64, usize) {
    let (mut closest, mut touching) = (f64::INFINITY, 0);
    // A contact distance that is not positive (or NaN) has no grid: every pair is looked at.
    if poses.len() <= 400 || contact.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        for (i, a) in poses.iter().enumerate() {
            for b in &poses[i + 1..] {
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let d = (dx * dx + dy * dy).sqrt(); // as the grid computes it
                closest = closest.min(d);
                touching += usize::from(d < contact);
            }
        }
        return (closest, touching);
    }
    let mut gate = RangeGate::new(contact);
    gate.rebuild(poses);
    for i in 0..poses.len() {
        gate.for_each_within(poses, i, contact, |j, _, _, d| {
            if j as usize > i {
                closest = closest.min(d);
                touching += 1;
            }
        });
    }
    (closest, touching)
}

pub fn separation(run: &Loaded, path: &Path) -> Result<()> {
    draw(run, path).map_err(boxed)
}

fn draw(run: &Loaded, path: &Path) -> DrawResult {
    let s = &run.scenario;
    let rb = s.vehicle.body_radius;
    let contact = 2.0 * rb;
    let series: Vec<(f64, f64, usize)> = run
        .frames
        .iter()
        .map(|f| {
            let pts: Vec<Pose> = f.mrvs.iter().map(|m| Pose::new(m.truth[0], m.truth[1], m.truth[2])).collect();
            let (closest, touching) = closest_and_touching(&pts, contact);
            (f.time, closest, touching)
        })
        .collect();
    let t_end = series.last().map_or(1.0, |p| p.0).max(1e-9);
    let finite = series.iter().map(|p| p.1).filter(|d| d.is_finite());
    let d_max = finite.fold(contact, f64::max).min(10.0 * contact.max(1.0));
    let n_max = series.iter().map(|p| p.2).max().unwrap_or(0).max(1);

    super::draw_png(path, (900, 700), |root| {
        let (top, bottom) = root.split_vertically(420);
        let law = format!(
            "control.safety = {}, control.repulsion_model = {}",
            format!("{:?}", s.control.safety).to_lowercase(),
            format!("{:?}", s.control.repulsion_model).to_lowercase()
        );
        let mut c = ChartBuilder::on(&top)
            .caption(format!("Closest pair of bodies ({law})"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..d_max * 1.05)?;
        c.configure_mesh().x_desc("t (s)").y_desc("smallest centre distance (m)").light_line_style(WHITE).draw()?;
        let line = |y: f64, colour: RGBColor, label: String, c: &mut ChartContext<_, _>| -> DrawResult {
            let style = colour.stroke_width(1);
            c.draw_series(DashedLineSeries::new([(0.0, y), (t_end, y)], 6, 4, style))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            Ok(())
        };
        line(contact, RGBColor(215, 25, 28), format!("contact, 2·r_b = {contact}"), &mut c)?;
        line(rb, RGBColor(120, 0, 0), format!("overlap, r_b = {rb}"), &mut c)?;
        if s.control.safety == Safety::Barrier {
            let keep = contact + s.control.safety_margin;
            line(keep, RGBColor(26, 150, 65), format!("kept by the barrier, 2·r_b + margin = {keep}"), &mut c)?;
        }
        let blue = RGBColor(43, 131, 186).stroke_width(2);
        c.draw_series(LineSeries::new(series.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, p.1)), blue))?
            .label("closest pair")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue));
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).draw()?;

        let mut c = ChartBuilder::on(&bottom)
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..(n_max as f64 * 1.1))?;
        c.configure_mesh().x_desc("t (s)").y_desc("pairs touching").light_line_style(WHITE).draw()?;
        c.draw_series(LineSeries::new(
            series.iter().map(|p| (p.0, p.2 as f64)),
            RGBColor(215, 25, 28).stroke_width(2),
        ))?;
        root.present()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_counts_what_brute_force_counts() {
        // 900 points on a jittered lattice, some pairs touching.
        let pts: Vec<Pose> = (0..900)
            .map(|k| {
                let (i, j) = ((k % 30) as f64, (k / 30) as f64);
                Pose::new(i * 2.1 + ((k * 7919) % 13) as f64 * 0.05, j * 2.1 + ((k * 104_729) % 11) as f64 * 0.05, 0.0)
            })
            .collect();
        let (c_grid, n_grid) = closest_and_touching(&pts, 2.0);
        let mut n = 0;
        let mut c = f64::INFINITY;
        for (i, a) in pts.iter().enumerate() {
            for b in &pts[i + 1..] {
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let d = (dx * dx + dy * dy).sqrt();
                c = c.min(d);
                n += usize::from(d < 2.0);
            }
        }
        assert!(n > 0);
        assert_eq!(n_grid, n);
        assert_eq!(c_grid, c, "the closest pair is within a cell's reach here");
    }
}

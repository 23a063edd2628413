//! Run maths, pure and below every sink: estimation errors, NEES and RMS windows
//! ([`estimation`]), and simulated time as every output writes it. The run folder
//! (`output/`), the figures, Foxglove and Monte Carlo all read these; none of them is read here.

pub mod estimation;

/// Simulated time as written: `k·dt` rounded to 1 ns, so 0.4·3 prints as 1.2.
pub fn time_text(t: f64) -> f64 {
    (t * 1e9).round() / 1e9
}

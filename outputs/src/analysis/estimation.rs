//! Estimation-error statistics of a run: RMS errors over time windows and mean NEES / NIS.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use model::wrap_angle;

/// Number of equal time windows of the RMS table.
pub const WINDOWS: usize = 10;

/// RMS errors over one time window.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct WindowRms {
    /// Window start and end (s).
    pub from: f64,
    pub to: f64,
    /// Samples (MRV-ticks) in the window.
    pub samples: u64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    /// Error of the range to target `r̂ − r`.
    pub range: f64,
    /// Error of the relative heading `φ̂ − φ`, `φ = atan2(−y, −x)` (direction to the target).
    pub bearing: f64,
}

/// Summary of the filter's errors over a run.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct EstimationSummary {
    pub windows: Vec<WindowRms>,
    /// Mean of `eᵀP⁻¹e` over MRV-ticks (3 for a consistent filter); `null` in truth mode.
    pub mean_nees: Option<f64>,
    /// Mean of NIS/dim over updates (1 for a consistent filter); `null` without updates.
    pub mean_nis_per_dim: Option<f64>,
    pub updates: u64,
}

#[derive(Debug, Clone, Default)]
struct Acc {
    n: u64,
    sq: [f64; 5],
}

/// Accumulates errors tick by tick.
#[derive(Debug, Clone)]
pub struct EstimationStats {
    duration: f64,
    windows: Vec<Acc>,
    nees_sum: f64,
    nees_n: u64,
    nis_sum: f64,
    nis_n: u64,
    with_covariance: bool,
}

/// Errors of one estimate against the truth: x, y, θ, range, bearing.
pub fn errors(truth: &[f64; 3], est: &[f64; 3]) -> [f64; 5] {
    let (r, re) = (truth[0].hypot(truth[1]), est[0].hypot(est[1]));
    let bearing =
        if r > 1e-9 && re > 1e-9 { wrap_angle((-est[1]).atan2(-est[0]) - (-truth[1]).atan2(-truth[0])) } else { 0.0 };
    [est[0] - truth[0], est[1] - truth[1], wrap_angle(est[2] - truth[2]), re - r, bearing]
}

/// `eᵀP⁻¹e` from the upper triangle of `P`; `None` when `P` is not positive definite.
pub fn nees(truth: &[f64; 3], est: &[f64; 3], cov: &[f64; 6]) -> Option<f64> {
    let p = Matrix3::new(cov[0], cov[1], cov[2], cov[1], cov[3], cov[4], cov[2], cov[4], cov[5]);
    let e = Vector3::new(est[0] - truth[0], est[1] - truth[1], wrap_angle(est[2] - truth[2]));
    let chol = p.cholesky()?;
    Some(e.dot(&chol.solve(&e)))
}

impl EstimationStats {
    pub fn new(duration: f64, with_covariance: bool) -> Self {
        Self {
            duration,
            windows: vec![Acc::default(); WINDOWS],
            nees_sum: 0.0,
            nees_n: 0,
            nis_sum: 0.0,
            nis_n: 0,
            with_covariance,
        }
    }

    /// One MRV at one tick: `est` for the errors, `(mean, cov)` for the NEES (the mixture's
    /// moments for a Gaussian sum, else `est` and its covariance).
    pub fn add(
        &mut self,
        time: f64,
        truth: &[f64; 3],
        est: &[f64; 3],
        (mean, cov): (&[f64; 3], &[f64; 6]),
        nis: f64,
        dim: u32,
    ) {
        let w = (((time / self.duration) * WINDOWS as f64) as usize).min(WINDOWS - 1);
        let e = errors(truth, est);
        let acc = &mut self.windows[w];
        acc.n += 1;
        for (s, v) in acc.sq.iter_mut().zip(e) {
            *s += v * v;
        }
        if self.with_covariance
            && let Some(v) = nees(truth, mean, cov)
        {
            self.nees_sum += v;
            self.nees_n += 1;
        }
        if dim > 0 {
            self.nis_sum += nis / f64::from(dim);
            self.nis_n += 1;
        }
    }

    pub fn summary(&self) -> EstimationSummary {
        let width = self.duration / WINDOWS as f64;
        let windows = self
            .windows
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let rms = |k: usize| if a.n > 0 { (a.sq[k] / a.n as f64).sqrt() } else { 0.0 };
                WindowRms {
                    from: i as f64 * width,
                    to: (i + 1) as f64 * width,
                    samples: a.n,
                    x: rms(0),
                    y: rms(1),
                    theta: rms(2),
                    range: rms(3),
                    bearing: rms(4),
                }
            })
            .collect();
        EstimationSummary {
            windows,
            mean_nees: (self.nees_n > 0).then(|| self.nees_sum / self.nees_n as f64),
            mean_nis_per_dim: (self.nis_n > 0).then(|| self.nis_sum / self.nis_n as f64),
            updates: self.nis_n,
        }
    }
}

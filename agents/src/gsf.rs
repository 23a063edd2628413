//! Gaussian-sum filter over bearing hypotheses (`estimator.kind = gsf`).
//!
//! A range + compass fix (Eqs. 32–33) says how far the MRV is from the target, never in which
//! direction: every point of the circle of radius `r̃` explains it. One EKF linearises that
//! circle at its estimate; when the estimate's bearing from the target is uncertain (the MRV
//! drove in radially, which never observes bearing, and is now close) the linearisation fails and
//! the filter settles on whichever side it was pushed to, often the mirror image `−p`. The sum
//! keeps several of the report's filters ([`crate::ekf`]), each a bearing hypothesis with a
//! weight:
//!
//! - **Split.** Before a range fix, a hypothesis whose bearing standard deviation
//!   `σ_φ = σ_t / r̂` (tangential position spread over its estimated range) exceeds
//!   `split_bearing` is replaced by children on its range circle, spaced at most `split_bearing`
//!   apart over `±3σ_φ` (the whole circle when that passes ±π), each with the tangential spread of
//!   its spacing, weighted by the parent's density at the child.
//! - **Update.** Each hypothesis takes the fix with its own linearisation (Eqs. 23–26); its weight
//!   is multiplied by the likelihood of its innovation, `N(ν; 0, S)`.
//! - **Prune and merge.** Hypotheses lighter than `prune_weight` are dropped; two whose positions
//!   are within `merge_distance` (squared Mahalanobis under the sum of their covariances) become
//!   one by moment matching.
//!
//! The MRV steers on the heaviest hypothesis; the moments of the whole mixture are what its
//! consistency (NEES) is judged on. With one hypothesis that never splits, every step is the
//! EKF's, bit for bit.

use nalgebra::{Matrix2, SVector, Vector2, Vector3};

use model::{Cov2, Cov3, Pose, TrackRates, Vehicle, wrap_angle};

use crate::ekf::{EkfError, FilterState, Propagation, predict, update};
use crate::estimator::{Fix, FixNoise};
use crate::measurement::{RANGE_SINGULAR, full_state, heading_only, range_heading};

/// The sum's settings (`estimator.*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GsfParams {
    /// `estimator.hypotheses`.
    pub max_hypotheses: usize,
    /// `estimator.split_bearing` (rad).
    pub split_bearing: f64,
    /// `estimator.prune_weight`.
    pub prune_weight: f64,
    /// `estimator.merge_distance`.
    pub merge_distance: f64,
    /// `estimator.reseed_nis`: when even the best-explaining hypothesis's NIS of a range fix is
    /// above this for [`RESEED_AFTER`] fixes in a row, every hypothesis is wrong and the sum
    /// starts again on the measured range circle; 0 never.
    pub reseed_nis: f64,
}

/// Range fixes in a row that no hypothesis explains before the sum is reseeded.
pub const RESEED_AFTER: u32 = 3;

impl GsfParams {
    pub fn from_estimator(e: &model::scenario::Estimator) -> Self {
        Self {
            max_hypotheses: e.hypotheses as usize,
            split_bearing: e.split_bearing,
            prune_weight: e.prune_weight,
            merge_distance: e.merge_distance,
            reseed_nis: e.reseed_nis,
        }
    }

    /// A sum held to one hypothesis that never splits, prunes, merges or reseeds: the report's
    /// EKF (`estimator.kind = ekf`).
    pub fn single() -> Self {
        Self {
            max_hypotheses: 1,
            split_bearing: f64::INFINITY,
            prune_weight: 0.0,
            merge_distance: 0.0,
            reseed_nis: 0.0,
        }
    }
}

/// One bearing hypothesis: an EKF and its weight (the weights of a sum add to 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hypothesis {
    pub weight: f64,
    pub filter: FilterState,
}

/// What one fix did to the sum, for the command and the record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SumUpdate {
    /// NIS and dimension of the heaviest hypothesis's update.
    pub nis: f64,
    pub dim: u32,
    /// Hypotheses that were split before this update.
    pub splits: u32,
    /// Whether no hypothesis explained this fix for the [`RESEED_AFTER`]-th time in a row, so
    /// that the sum was started again on the measured range circle.
    pub reseeded: bool,
    /// The smallest NIS of any hypothesis's update.
    min_nis: f64,
}

/// The Gaussian sum of one MRV. Hypotheses are kept heaviest first.
#[derive(Debug, Clone)]
pub struct GaussianSum {
    params: GsfParams,
    hyps: Vec<Hypothesis>,
    /// Reused between fixes so a tick allocates nothing.
    scratch: Vec<Hypothesis>,
    loglik: Vec<f64>,
    /// Range fixes in a row that no hypothesis explained.
    unexplained: u32,
}

impl GaussianSum {
    /// A sum of one hypothesis: the initial estimate with weight 1.
    pub fn new(initial: FilterState, params: GsfParams) -> Self {
        let cap = params.max_hypotheses.max(1);
        let mut hyps = Vec::with_capacity(cap);
        hyps.push(Hypothesis { weight: 1.0, filter: initial });
        Self { params, hyps, scratch: Vec::with_capacity(cap), loglik: Vec::with_capacity(cap), unexplained: 0 }
    }

    /// Heaviest first; never empty.
    pub fn hypotheses(&self) -> &[Hypothesis] {
        &self.hyps
    }

    /// The heaviest hypothesis: the estimate the MRV steers on.
    pub fn best(&self) -> &FilterState {
        &self.hyps[0].filter
    }

    /// Eqs. 3 and 11–12 for every hypothesis, with the same odometry.
    pub fn predict(&mut self, w_m: &TrackRates, dt: f64, q: &Cov2, v: &Vehicle, how: Propagation) {
        for h in &mut self.hyps {
            h.filter = predict(&h.filter, w_m, dt, q, v, how);
        }
    }

    /// Eqs. 23–26 with `fix` through its measurement model, on every hypothesis.
    pub fn update(&mut self, fix: &Fix, noise: &FixNoise, joseph: bool) -> Result<SumUpdate, EkfError> {
        match *fix {
            Fix::Full { position, heading } => self.update_full(position, heading, &noise.full, joseph),
            Fix::RangeHeading { range, heading } => self.update_range_heading(range, heading, &noise.partial, joseph),
            Fix::Heading { heading, variance } => self.update_heading(heading, variance, joseph),
        }
    }

    /// A range + compass fix (Eqs. 32–33): split uncertain bearings, update every hypothesis,
    /// reweight by its innovation likelihood, prune and merge.
    pub fn update_range_heading(
        &mut self,
        range: f64,
        heading: f64,
        lambda: &Vector2<f64>,
        joseph: bool,
    ) -> Result<SumUpdate, EkfError> {
        let splits = self.split_bearings(range);
        let mut r = self.reweigh(|f| match range_heading(&f.x, range, heading) {
            Some((nu, h)) => update(f, nu, &h, lambda, joseph)
                .map(|(f, i)| (f, i.nis, log_likelihood(i.s.determinant(), i.nis, 2), 2)),
            None => heading_step(f, heading, lambda.y, joseph),
        })?;
        r.splits = splits;
        let p = self.params;
        self.unexplained = if p.reseed_nis > 0.0 && r.min_nis > p.reseed_nis { self.unexplained + 1 } else { 0 };
        if self.unexplained >= RESEED_AFTER {
            self.reseed(range, lambda.x);
            self.unexplained = 0;
            r.reseeded = true;
        }
        Ok(r)
    }

    /// Replaces every hypothesis by `max_hypotheses` equally weighted ones spread over the
    /// whole circle of the measured range, with the heaviest's heading: what is left when the
    /// fixes contradict every bearing the sum held.
    fn reseed(&mut self, range: f64, range_var: f64) {
        use std::f64::consts::PI;
        let best = self.hyps[0].filter;
        let k = self.params.max_hypotheses.max(1);
        let step = 2.0 * PI / k as f64;
        let rho = range.max(RANGE_SINGULAR * 1e3);
        let phi = best.x.y.atan2(best.x.x);
        let var_tan = (rho * step * 0.5).powi(2);
        self.hyps.clear();
        self.hyps.extend((0..k).map(|i| Hypothesis {
            weight: 1.0 / k as f64,
            filter: on_circle(rho, phi + step * i as f64, 4.0 * range_var, var_tan, best.x.z, best.p[(2, 2)]),
        }));
    }

    /// A full-state fix (Eq. 27): no ambiguity, so no split; every hypothesis is updated and
    /// reweighted, which collapses the sum onto the fixed position.
    pub fn update_full(
        &mut self,
        position: [f64; 2],
        heading: f64,
        lambda: &Vector3<f64>,
        joseph: bool,
    ) -> Result<SumUpdate, EkfError> {
        self.reweigh(|f| {
            let (nu, h) = full_state(&f.x, position, heading);
            update(f, nu, &h, lambda, joseph).map(|(f, i)| (f, i.nis, log_likelihood(i.s.determinant(), i.nis, 3), 3))
        })
    }

    /// The compass alone (the target is out of sensing range).
    pub fn update_heading(&mut self, heading: f64, var: f64, joseph: bool) -> Result<SumUpdate, EkfError> {
        self.reweigh(|f| heading_step(f, heading, var, joseph))
    }

    /// The mixture's mean and covariance (moment matching), headings averaged about the
    /// heaviest hypothesis's so that ±π does not tear them apart.
    pub fn moments(&self) -> FilterState {
        moments(&self.hyps)
    }

    /// Runs `step` on every hypothesis; hypotheses whose update is refused are dropped unless
    /// every one is (then the sum is kept as it was and the first error returned).
    fn reweigh(
        &mut self,
        step: impl Fn(&FilterState) -> Result<(FilterState, f64, f64, u32), EkfError>,
    ) -> Result<SumUpdate, EkfError> {
        if let [only] = self.hyps.as_mut_slice() {
            // A sum of one (the EKF): no weights to compute, and its weight is 1 whatever the
            // likelihood, even a NaN one; a refused update keeps it as it was.
            let (f, n, _, dim) = step(&only.filter)?;
            *only = Hypothesis { weight: 1.0, filter: f };
            return Ok(SumUpdate { nis: n, dim, splits: 0, reseeded: false, min_nis: n });
        }
        self.scratch.clear();
        self.loglik.clear();
        let mut first_err = None;
        let mut dims = [0u32; 64];
        let mut nis = [0f64; 64];
        for h in &self.hyps {
            match step(&h.filter) {
                Ok((f, n, ll, dim)) => {
                    dims[self.scratch.len()] = dim;
                    nis[self.scratch.len()] = n;
                    self.scratch.push(Hypothesis { weight: h.weight, filter: f });
                    self.loglik.push(ll);
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        if self.scratch.is_empty() {
            return Err(first_err.expect("a sum is never empty"));
        }
        let top = self.loglik.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut total = 0.0;
        for (h, ll) in self.scratch.iter_mut().zip(&self.loglik) {
            h.weight *= (ll - top).exp();
            total += h.weight;
        }
        if !(total > 0.0 && total.is_finite()) {
            // Every weight underflowed: the likelihoods alone decide.
            total = 0.0;
            for (h, ll) in self.scratch.iter_mut().zip(&self.loglik) {
                h.weight = (ll - top).exp();
                total += h.weight;
            }
        }
        // Remember which updated hypothesis is heaviest, to report its NIS.
        let best = (0..self.scratch.len())
            .max_by(|&a, &b| self.scratch[a].weight.total_cmp(&self.scratch[b].weight).then(b.cmp(&a)))
            .expect("not empty");
        let (best_nis, best_dim) = (nis[best], dims[best]);
        let min_nis = nis[..self.scratch.len()].iter().copied().fold(f64::INFINITY, f64::min);
        for h in &mut self.scratch {
            h.weight /= total;
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
        self.prune_and_merge();
        Ok(SumUpdate { nis: best_nis, dim: best_dim, splits: 0, reseeded: false, min_nis })
    }

    /// Replaces each hypothesis whose bearing is too uncertain by bearing children, as far as
    /// `max_hypotheses` allows; returns how many were split.
    fn split_bearings(&mut self, range: f64) -> u32 {
        if self.params.max_hypotheses < 2 {
            // The EKF: no room for children.
            return 0;
        }
        let p = self.params;
        let n = self.hyps.len();
        self.scratch.clear();
        let mut splits = 0;
        for (idx, h) in self.hyps.iter().enumerate() {
            let still_to_place = n - idx - 1;
            let free = p.max_hypotheses.saturating_sub(self.scratch.len() + still_to_place);
            match bearing_children(h, range, &p, free, &mut self.scratch) {
                true => splits += 1,
                false => self.scratch.push(*h),
            }
        }
        std::mem::swap(&mut self.hyps, &mut self.scratch);
        if splits > 0 {
            self.sort();
        }
        splits
    }

    fn prune_and_merge(&mut self) {
        self.sort();
        let p = self.params;
        // The heaviest is never pruned.
        let keep = self.hyps.iter().skip(1).take_while(|h| h.weight >= p.prune_weight).count() + 1;
        self.hyps.truncate(keep);
        let mut i = 0;
        while i < self.hyps.len() {
            let mut j = i + 1;
            while j < self.hyps.len() {
                if position_distance2(&self.hyps[i].filter, &self.hyps[j].filter) < p.merge_distance {
                    let pair = [self.hyps[i], self.hyps[j]];
                    let w = pair[0].weight + pair[1].weight;
                    self.hyps[i] = Hypothesis { weight: w, filter: moments(&pair) };
                    self.hyps.remove(j);
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
        let total: f64 = self.hyps.iter().map(|h| h.weight).sum();
        for h in &mut self.hyps {
            h.weight /= total;
        }
        self.sort();
    }

    /// Heaviest first; ties keep their order (the sort is stable), so runs are deterministic.
    fn sort(&mut self) {
        self.hyps.sort_by(|a, b| b.weight.total_cmp(&a.weight));
    }
}

/// One hypothesis's compass-only update, with its NIS, log-likelihood and dimension.
fn heading_step(
    f: &FilterState,
    heading: f64,
    var: f64,
    joseph: bool,
) -> Result<(FilterState, f64, f64, u32), EkfError> {
    let (nu, h) = heading_only(&f.x, heading);
    update(f, nu, &h, &SVector::<f64, 1>::new(var), joseph)
        .map(|(f, i)| (f, i.nis, log_likelihood(i.s.determinant(), i.nis, 1), 1))
}

/// `ln N(ν; 0, S)` of an `m`-dimensional innovation, from `det S` and `νᵀS⁻¹ν`: the weight
/// factor of a hypothesis's update. (The update's Cholesky already proved `S` positive definite;
/// the closed-form determinant of a 1×1 to 3×3 matrix is cheaper than a second factorisation.)
fn log_likelihood(det_s: f64, nis: f64, m: u32) -> f64 {
    -0.5 * (nis + det_s.max(f64::MIN_POSITIVE).ln() + f64::from(m) * (2.0 * std::f64::consts::PI).ln())
}

/// A hypothesis on the circle of radius `rho` at bearing `b` from the target: radial and
/// tangential position variances, the heading and its variance, no cross terms.
fn on_circle(rho: f64, b: f64, var_rad: f64, var_tan: f64, heading: f64, var_heading: f64) -> FilterState {
    let (sb, cb) = b.sin_cos();
    let (u, t) = (Vector2::new(cb, sb), Vector2::new(-sb, cb));
    let pos = u * u.transpose() * var_rad + t * t.transpose() * var_tan;
    let mut p = Cov3::zeros();
    p.fixed_view_mut::<2, 2>(0, 0).copy_from(&pos);
    p[(2, 2)] = var_heading;
    FilterState { x: Pose::new(rho * cb, rho * sb, heading), p }
}

/// Squared Mahalanobis distance of two hypotheses' positions under the sum of their position
/// covariances.
fn position_distance2(a: &FilterState, b: &FilterState) -> f64 {
    let d = Vector2::new(a.x.x - b.x.x, a.x.y - b.x.y);
    let s: Matrix2<f64> = a.p.fixed_view::<2, 2>(0, 0) + b.p.fixed_view::<2, 2>(0, 0);
    match s.cholesky() {
        Some(c) => d.dot(&c.solve(&d)),
        None => f64::INFINITY,
    }
}

/// Moment matching of weighted hypotheses (weights need not add to 1).
fn moments(hyps: &[Hypothesis]) -> FilterState {
    let reference = hyps[0].filter.x.z;
    let total: f64 = hyps.iter().map(|h| h.weight).sum();
    let unwrap = |x: &Pose| Pose::new(x.x, x.y, reference + wrap_angle(x.z - reference));
    let mut mean = Pose::zeros();
    for h in hyps {
        mean += unwrap(&h.filter.x) * (h.weight / total);
    }
    let mut p = Cov3::zeros();
    for h in hyps {
        let d = unwrap(&h.filter.x) - mean;
        p += (h.filter.p + d * d.transpose()) * (h.weight / total);
    }
    FilterState { x: mean, p: (p + p.transpose()) * 0.5 }
}

/// Splits `h` into bearing children appended to `out` when its bearing standard deviation
/// exceeds `split_bearing` and at least two slots are `free`; false (nothing appended) otherwise.
///
/// The children sit on the hypothesis's own range circle, so that the fix then weighs them as
/// it weighs every other hypothesis; but a hypothesis whose spread covers the target (its
/// estimated range under two standard deviations) has no meaningful circle of its own, and its
/// children go on the measured range `range`, each with the tangential spread of its spacing
/// there.
fn bearing_children(h: &Hypothesis, range: f64, p: &GsfParams, free: usize, out: &mut Vec<Hypothesis>) -> bool {
    use std::f64::consts::PI;
    if free < 2 {
        return false;
    }
    let x = h.filter.x;
    let pos = h.filter.p.fixed_view::<2, 2>(0, 0).into_owned();
    let r_hat = x.x.hypot(x.y);
    let (phi, sigma_phi) = if r_hat > RANGE_SINGULAR {
        let t = Vector2::new(-x.y, x.x) / r_hat;
        (x.y.atan2(x.x), t.dot(&(pos * t)).max(0.0).sqrt() / r_hat)
    } else {
        (0.0, f64::INFINITY)
    };
    // A NaN on either side is not wider: no split.
    if sigma_phi.partial_cmp(&p.split_bearing) != Some(std::cmp::Ordering::Greater) {
        return false;
    }
    let whole = 3.0 * sigma_phi >= PI;
    let half = if whole { PI } else { 3.0 * sigma_phi };
    let wanted = ((2.0 * half) / p.split_bearing).ceil() as usize;
    let k = wanted.clamp(2, free);
    let step = 2.0 * half / k as f64;
    let sigma_max = {
        let (a, b, c) = (pos[(0, 0)], pos[(0, 1)], pos[(1, 1)]);
        (0.5 * (a + c) + (0.25 * (a - c) * (a - c) + b * b).sqrt()).max(0.0).sqrt()
    };
    let rho = if r_hat >= 2.0 * sigma_max { r_hat } else { range.max(RANGE_SINGULAR * 1e3) };
    let first = out.len();
    let var_tan = (rho * step * 0.5).powi(2);
    let mut total = 0.0;
    for i in 0..k {
        let b = if whole { phi + step * i as f64 } else { phi - half + step * (i as f64 + 0.5) };
        let u = Vector2::new(b.cos(), b.sin());
        let child = on_circle(rho, b, u.dot(&(pos * u)).max(0.0), var_tan, x.z, h.filter.p[(2, 2)]);
        // The parent's density at the child, spread by the child's own covariance.
        let d = Vector2::new(child.x.x - x.x, child.x.y - x.y);
        let s = pos + child.p.fixed_view::<2, 2>(0, 0);
        let density = match s.cholesky() {
            Some(c) => (-0.5 * d.dot(&c.solve(&d))).exp() / s.determinant().max(f64::MIN_POSITIVE).sqrt(),
            None => 0.0,
        };
        out.push(Hypothesis { weight: density, filter: child });
        total += density;
    }
    if !(total > 0.0 && total.is_finite()) {
        for c in &mut out[first..] {
            c.weight = h.weight / k as f64;
        }
    } else {
        for c in &mut out[first..] {
            c.weight *= h.weight / total;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ekf;
    use model::Vehicle;

    fn params() -> GsfParams {
        GsfParams { max_hypotheses: 16, split_bearing: 0.25, prune_weight: 1e-3, merge_distance: 0.5, reseed_nis: 13.8 }
    }

    #[test]
    fn a_sum_that_never_splits_is_the_ekf_bit_for_bit() {
        let v = Vehicle::default();
        let q = Matrix2::identity() * 0.01;
        let lam = Vector2::new(0.25, 1e-4);
        let start =
            FilterState { x: Pose::new(80.0, -40.0, 0.5), p: Cov3::from_diagonal(&Vector3::new(25.0, 25.0, 0.01)) };
        let mut ekf_state = start;
        let mut sum = GaussianSum::new(start, GsfParams { split_bearing: 10.0, reseed_nis: 0.0, ..params() });
        for k in 0..200 {
            let w = TrackRates::new(2.0 + 0.01 * k as f64, 1.8);
            ekf_state = ekf::predict(&ekf_state, &w, 0.4, &q, &v, Propagation::Discrete);
            sum.predict(&w, 0.4, &q, &v, Propagation::Discrete);
            let range = 90.0 - 0.2 * k as f64;
            let (nu, h) = range_heading(&ekf_state.x, range, 0.5).expect("regular");
            ekf_state = ekf::update(&ekf_state, nu, &h, &lam, false).expect("spd").0;
            sum.update_range_heading(range, 0.5, &lam, false).expect("spd");
            assert_eq!(sum.hypotheses().len(), 1);
            assert_eq!(*sum.best(), ekf_state);
        }
    }

    #[test]
    fn the_single_sum_is_the_ekf_where_a_sum_would_split_and_where_the_ekf_refuses_or_is_singular() {
        let v = Vehicle::default();
        let q = Matrix2::identity() * 0.01;
        let noise = FixNoise { full: Vector3::new(0.04, 0.04, 1e-4), partial: Vector2::new(0.25, 1e-4) };
        // On the target with 50 m of spread: every bearing is possible (a gsf sum splits here),
        // and the range row is singular.
        let start =
            FilterState { x: Pose::new(0.0, 0.0, 0.5), p: Cov3::from_diagonal(&Vector3::new(2500.0, 2500.0, 0.1)) };
        let mut ekf_state = start;
        let mut sum = GaussianSum::new(start, GsfParams::single());
        let fixes = [
            Fix::RangeHeading { range: 30.0, heading: 0.4 },
            Fix::RangeHeading { range: 29.0, heading: f64::NAN },
            Fix::Heading { heading: 0.45, variance: 1e-4 },
            Fix::Full { position: [3.0, 4.0], heading: 0.5 },
            Fix::RangeHeading { range: 5.5, heading: 0.5 },
        ];
        for (k, fix) in fixes.iter().cycle().take(60).enumerate() {
            let w = TrackRates::new(1.0 + 0.01 * k as f64, 0.9);
            ekf_state = ekf::predict(&ekf_state, &w, 0.4, &q, &v, Propagation::Euler);
            sum.predict(&w, 0.4, &q, &v, Propagation::Euler);
            let expected = match *fix {
                Fix::RangeHeading { range, heading } => match range_heading(&ekf_state.x, range, heading) {
                    Some((nu, h)) => ekf::update(&ekf_state, nu, &h, &noise.partial, true).map(|r| r.0),
                    None => {
                        let (nu, h) = heading_only(&ekf_state.x, heading);
                        ekf::update(&ekf_state, nu, &h, &SVector::<f64, 1>::new(noise.partial.y), true).map(|r| r.0)
                    }
                },
                Fix::Heading { heading, variance } => {
                    let (nu, h) = heading_only(&ekf_state.x, heading);
                    ekf::update(&ekf_state, nu, &h, &SVector::<f64, 1>::new(variance), true).map(|r| r.0)
                }
                Fix::Full { position, heading } => {
                    let (nu, h) = full_state(&ekf_state.x, position, heading);
                    ekf::update(&ekf_state, nu, &h, &noise.full, true).map(|r| r.0)
                }
            };
            let got = sum.update(fix, &noise, true);
            assert_eq!(got.is_ok(), expected.is_ok(), "fix {k}: {fix:?}");
            if let Ok(f) = expected {
                ekf_state = f;
            }
            assert_eq!(sum.hypotheses().len(), 1);
            assert_eq!(sum.hypotheses()[0].weight, 1.0);
            assert_eq!(*sum.best(), ekf_state, "fix {k}: {fix:?}");
        }
    }

    #[test]
    fn an_uncertain_bearing_splits_into_weighted_children_that_keep_the_moments_near() {
        // At 5 m with 5 m of spread, every bearing is possible.
        let start =
            FilterState { x: Pose::new(5.0, 0.0, 0.0), p: Cov3::from_diagonal(&Vector3::new(25.0, 25.0, 0.01)) };
        let mut sum = GaussianSum::new(start, params());
        let u = sum.update_range_heading(5.0, 0.0, &Vector2::new(0.25, 1e-4), false).expect("spd");
        assert_eq!(u.splits, 1);
        let hs = sum.hypotheses();
        assert!(hs.len() >= 8, "{} hypotheses", hs.len());
        let total: f64 = hs.iter().map(|h| h.weight).sum();
        assert!((total - 1.0).abs() < 1e-12);
        // The child at the parent's bearing outweighs its mirror, which is still kept.
        let near = hs.iter().filter(|h| h.filter.x.x > 0.0).map(|h| h.weight).sum::<f64>();
        assert!(near > 0.5 && near < 0.999, "weight on the parent's side {near}");
        for h in hs {
            let r = h.filter.x.x.hypot(h.filter.x.y);
            assert!((r - 5.0).abs() < 1.0, "child at range {r}");
            assert!(h.filter.p.cholesky().is_some());
        }
    }

    #[test]
    fn a_confident_bearing_is_not_split() {
        let start =
            FilterState { x: Pose::new(100.0, 0.0, 0.0), p: Cov3::from_diagonal(&Vector3::new(25.0, 25.0, 0.01)) };
        let mut sum = GaussianSum::new(start, params());
        let u = sum.update_range_heading(100.0, 0.0, &Vector2::new(0.25, 1e-4), false).expect("spd");
        assert_eq!((u.splits, sum.hypotheses().len()), (0, 1));
    }

    #[test]
    fn the_budget_caps_the_children() {
        let start =
            FilterState { x: Pose::new(1.0, 0.0, 0.0), p: Cov3::from_diagonal(&Vector3::new(25.0, 25.0, 0.01)) };
        let mut sum = GaussianSum::new(start, GsfParams { max_hypotheses: 4, ..params() });
        sum.update_range_heading(5.0, 0.0, &Vector2::new(0.25, 1e-4), false).expect("spd");
        assert!(sum.hypotheses().len() <= 4);
        let mut one = GaussianSum::new(start, GsfParams { max_hypotheses: 1, ..params() });
        let u = one.update_range_heading(5.0, 0.0, &Vector2::new(0.25, 1e-4), false).expect("spd");
        assert_eq!((u.splits, one.hypotheses().len()), (0, 1));
    }

    #[test]
    fn a_sum_no_fix_explains_starts_again_on_the_range_circle() {
        // Locked onto the mirror (−10, 0) of the truth (10, 0) with a tiny covariance, driving
        // east, away from the target: the fixes say the range grows, the sum says it shrinks.
        let start =
            FilterState { x: Pose::new(-10.0, 0.0, 0.0), p: Cov3::from_diagonal(&Vector3::new(0.01, 0.01, 1e-4)) };
        let mut sum = GaussianSum::new(start, params());
        let (v, q, lam) = (Vehicle::default(), Matrix2::identity() * 1e-4, Vector2::new(0.25, 1e-4));
        let mut reseeded_at = None;
        for k in 1..=10 {
            sum.predict(&TrackRates::new(2.0, 2.0), 0.4, &q, &v, Propagation::Discrete);
            let range = 10.0 + 0.4 * k as f64;
            let u = sum.update_range_heading(range, 0.0, &lam, false).expect("spd");
            if u.reseeded {
                reseeded_at = Some(k);
                assert_eq!(sum.hypotheses().len(), 16);
                for h in sum.hypotheses() {
                    assert!((h.filter.x.x.hypot(h.filter.x.y) - range).abs() < 1e-9);
                }
                break;
            }
        }
        let at = reseeded_at.expect("never reseeded");
        assert!(at >= RESEED_AFTER as usize, "reseeded after {at} fixes");
        // Off with 0.
        let mut off = GaussianSum::new(start, GsfParams { reseed_nis: 0.0, ..params() });
        for k in 1..=10 {
            off.predict(&TrackRates::new(2.0, 2.0), 0.4, &q, &v, Propagation::Discrete);
            assert!(!off.update_range_heading(10.0 + 0.4 * k as f64, 0.0, &lam, false).expect("spd").reseeded);
        }
    }

    #[test]
    fn moments_of_two_mirror_hypotheses_sit_between_them() {
        let f = |x: f64| FilterState { x: Pose::new(x, 0.0, 3.1), p: Cov3::identity() };
        let mut b = f(-4.0);
        b.x.z = -3.1; // the same heading across ±π
        let m = moments(&[Hypothesis { weight: 0.5, filter: f(4.0) }, Hypothesis { weight: 0.5, filter: b }]);
        assert!(m.x.x.abs() < 1e-12);
        assert!((wrap_angle(m.x.z) - std::f64::consts::PI).abs() < 1e-9);
        assert!((m.p[(0, 0)] - 17.0).abs() < 1e-9);
        assert!(m.p[(2, 2)] < 1.002, "headings ±0.04 rad about π, not 6 rad apart: {}", m.p[(2, 2)]);
    }

    #[test]
    fn close_hypotheses_merge_and_light_ones_are_pruned() {
        let h = |x: f64, w: f64| Hypothesis {
            weight: w,
            filter: FilterState { x: Pose::new(x, 0.0, 0.0), p: Cov3::identity() },
        };
        let mut sum = GaussianSum::new(h(0.0, 1.0).filter, params());
        sum.hyps = vec![h(10.0, 0.5), h(10.1, 0.3), h(-10.0, 0.1995), h(30.0, 0.0005)];
        sum.prune_and_merge();
        let hs = sum.hypotheses();
        assert_eq!(hs.len(), 2);
        assert!((hs[0].weight - 0.8 / 0.9995).abs() < 1e-12);
        assert!((hs[0].filter.x.x - (10.0 * 0.5 + 10.1 * 0.3) / 0.8).abs() < 1e-12);
    }
}

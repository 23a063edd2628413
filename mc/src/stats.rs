//! Small statistics used by the consistency tests and the Monte Carlo study: the
//! distributions are `statrs`'s (Student t, normal, χ²), the tests on them are here: Student
//! t intervals of a mean and the Wilcoxon signed-rank test of paired differences.

use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};

/// Inverse of the standard normal CDF, for `0 < p < 1`.
pub fn normal_quantile(p: f64) -> f64 {
    standard_normal().inverse_cdf(p)
}

/// The standard normal CDF.
pub fn normal_cdf(z: f64) -> f64 {
    standard_normal().cdf(z)
}

fn standard_normal() -> Normal {
    Normal::standard()
}

/// Quantile `p` of the χ² distribution with `k` degrees of freedom.
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    match ChiSquared::new(k) {
        Ok(d) if p > 0.0 && p < 1.0 => invert(|x| d.cdf(x), p, 0.0, k.max(1.0)),
        _ => f64::NAN,
    }
}

/// `x` with `cdf(x) = p`, for a continuous increasing `cdf`, to full double precision: the
/// bracket `[lo, hi]` is doubled upwards until it holds `p`, then halved. (`statrs`'s own
/// `inverse_cdf` searches with a loose tolerance: its χ²(300) 2.5 % quantile is 253.51, not
/// 253.91, and its Student t quantiles drift for large degrees of freedom.)
fn invert(cdf: impl Fn(f64) -> f64, p: f64, mut lo: f64, mut hi: f64) -> f64 {
    while cdf(hi) < p {
        lo = hi;
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if cdf(mid) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// Two-sided 95 % bounds of the mean of `m` independent χ²(n) variables.
pub fn mean_chi2_bounds(n: f64, m: f64) -> (f64, f64) {
    (chi2_quantile(0.025, n * m) / m, chi2_quantile(0.975, n * m) / m)
}

/// Mean, sample standard deviation and the half-width of the 95 % confidence interval of the
/// mean (Student t quantile).
pub fn mean_sd_ci(xs: &[f64]) -> (f64, f64, f64) {
    let n = xs.len() as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, 0.0, f64::INFINITY);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let sd = var.sqrt();
    (mean, sd, student_t975(n - 1.0) * sd / n.sqrt())
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom: the factor of a two-sided
/// 95 % interval of a mean of `dof + 1` samples.
pub fn student_t975(dof: f64) -> f64 {
    student_t_quantile(0.975, dof)
}

/// Quantile `p` (0 < p < 1) of Student's t with `dof` > 0 degrees of freedom (NaN outside).
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, dof);
    }
    StudentsT::new(0.0, 1.0, dof).map_or(f64::NAN, |d| invert(|t| d.cdf(t), p, 0.0, 1.0))
}

/// CDF of Student's t with `dof` degrees of freedom.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    StudentsT::new(0.0, 1.0, dof).map_or(f64::NAN, |d| d.cdf(t))
}

/// The Wilcoxon signed-rank test of paired differences `d` (two-sided, H₀: symmetric about
/// 0). Zero differences are dropped (Wilcoxon's own rule) and tied `|d|` share their mean
/// rank. With at most [`WILCOXON_EXACT_MAX`] non-zero differences the p-value is exact: every
/// sign pattern over the ranks as they are, ties included (the permutation distribution; for
/// untied ranks it is `scipy.stats.wilcoxon`'s exact p, for tied ones scipy counts untied ranks
/// instead). Above it, the normal approximation of `W⁺` with the tie correction of its
/// variance and no continuity correction (scipy's default). `None` when no difference is
/// non-zero.
pub fn wilcoxon_signed_rank(d: &[f64]) -> Option<Wilcoxon> {
    let mut nz: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0 && x.is_finite()).collect();
    let n = nz.len();
    if n == 0 {
        return None;
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Mean ranks (1-based) of the sorted |d|, and the sizes of the tie groups.
    let mut ranks = vec![0.0; n];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        let mean_rank = (i + j) as f64 / 2.0 + 1.0;
        ranks[i..=j].fill(mean_rank);
        if j > i {
            ties.push((j - i + 1) as f64);
        }
        i = j + 1;
    }
    let w_plus: f64 = nz.iter().zip(&ranks).filter(|(x, _)| **x > 0.0).map(|(_, r)| r).sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let w = w_plus.min(total - w_plus);
    let p = if n <= WILCOXON_EXACT_MAX {
        exact_signed_rank_p(&ranks, w)
    } else {
        let nf = n as f64;
        let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties.iter().map(|t| t * t * t - t).sum::<f64>() / 48.0;
        if var > 0.0 { (2.0 * normal_cdf((w - total / 2.0) / var.sqrt())).min(1.0) } else { 1.0 }
    };
    Some(Wilcoxon { n_nonzero: n, w_plus, p })
}

/// The largest number of non-zero differences whose Wilcoxon p-value is counted exactly.
pub const WILCOXON_EXACT_MAX: usize = 50;

/// What [`wilcoxon_signed_rank`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wilcoxon {
    /// Differences that were not zero (the test's n).
    pub n_nonzero: usize,
    /// The sum of the ranks of the positive differences.
    pub w_plus: f64,
    /// The two-sided p-value.
    pub p: f64,
}

/// `2·P(W ≤ w)` (capped at 1) for the signed-rank statistic over `ranks` (mean ranks, so
/// halves where ties are): the share of the `2ⁿ` sign patterns whose positive ranks sum to at
/// most `w`, counted over the doubled (whole) ranks.
fn exact_signed_rank_p(ranks: &[f64], w: f64) -> f64 {
    let doubled: Vec<usize> = ranks.iter().map(|r| (2.0 * r).round() as usize).collect();
    let max: usize = doubled.iter().sum();
    // counts[s]: sign patterns whose positive doubled ranks sum to s (as f64: exact to 2⁵³).
    let mut counts = vec![0.0f64; max + 1];
    counts[0] = 1.0;
    for &r in &doubled {
        for s in (r..=max).rev() {
            counts[s] += counts[s - r];
        }
    }
    let limit = ((2.0 * w).round() as usize).min(max);
    let below: f64 = counts[..=limit].iter().sum();
    (2.0 * below / 2f64.powi(ranks.len() as i32)).min(1.0)
}

/// Median of a copy of `xs`.
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tables() {
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-5);
        assert!((normal_quantile(0.025) + 1.959964).abs() < 1e-5);
        // χ²(300): 2.5 % = 253.912, 97.5 % = 349.874 (scipy.stats.chi2.ppf).
        assert!((chi2_quantile(0.025, 300.0) - 253.912_322_6).abs() < 1e-6);
        assert!((chi2_quantile(0.975, 300.0) - 349.874_468_83).abs() < 1e-6);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    }

    #[test]
    fn student_t_matches_closed_forms_and_tables() {
        // ν = 1 (Cauchy): t = tan(π(p − ½)); ν = 2: t = (2p − 1)·√(2 / (4p(1 − p))).
        let p = 0.975;
        let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
        let two = (2.0 * p - 1.0) * (2.0 / (4.0 * p * (1.0 - p))).sqrt();
        assert!((student_t975(1.0) - cauchy).abs() < 1e-8, "{}", student_t975(1.0));
        assert!((student_t975(2.0) - two).abs() < 1e-8, "{}", student_t975(2.0));
        assert!((cauchy - 12.706_2).abs() < 1e-4 && (two - 4.302_7).abs() < 1e-4);
        // Published t(0.975) values (e.g. NIST/SEMATECH e-Handbook, Table 1.3.6.7.2).
        for (dof, t) in
            [(3.0, 3.182), (4.0, 2.776), (5.0, 2.571), (9.0, 2.262), (10.0, 2.228), (30.0, 2.042), (100.0, 1.984)]
        {
            assert!((student_t975(dof) - t).abs() < 5e-4, "ν = {dof}: {} (table {t})", student_t975(dof));
        }
        // Large ν tends to the normal quantile; the lower tail mirrors the upper.
        assert!((student_t975(1e7) - normal_quantile(0.975)).abs() < 1e-5);
        assert!((student_t_quantile(0.025, 7.0) + student_t975(7.0)).abs() < 1e-12);
        assert!((student_t_cdf(student_t975(6.0), 6.0) - 0.975).abs() < 1e-10);
        assert!(student_t_quantile(0.0, 3.0).is_nan() && student_t_quantile(0.5, 0.0).is_nan());
    }

    /// Every sign pattern of `d`'s non-zero differences, counted by brute force: the exact
    /// two-sided p of the signed-rank statistic, ties and all.
    fn brute_force_p(d: &[f64]) -> f64 {
        let w = wilcoxon_signed_rank(d).expect("a test");
        let mut nz: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
        nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        let ranks: Vec<f64> = (0..nz.len())
            .map(|i| {
                let same: Vec<usize> = (0..nz.len()).filter(|&j| nz[j].abs() == nz[i].abs()).collect();
                same.iter().map(|&j| j as f64 + 1.0).sum::<f64>() / same.len() as f64
            })
            .collect();
        let total: f64 = ranks.iter().sum();
        let t = w.w_plus.min(total - w.w_plus);
        let n = ranks.len();
        let below = (0u64..1 << n)
            .filter(|mask| (0..n).filter(|i| mask >> i & 1 == 1).map(|i| ranks[i]).sum::<f64>() <= t + 1e-9)
            .count();
        (2.0 * below as f64 / (1u64 << n) as f64).min(1.0)
    }

    #[test]
    fn the_signed_rank_test_matches_scipy_and_counts_ties_exactly() {
        // Reference p-values of scipy.stats.wilcoxon 1.17.1 (defaults: zero_method "wilcox",
        // correction False, method "auto": exact up to 50 differences, normal above).
        let untied = [1.0, 2.0, -3.0, 4.0, 5.0, 6.0, -7.0, 8.0, 9.0, 10.0];
        let w = wilcoxon_signed_rank(&untied).expect("a test");
        assert_eq!((w.n_nonzero, w.w_plus), (10, 45.0));
        assert!((w.p - 0.083_984_375).abs() < 1e-12, "{}", w.p);
        assert!((wilcoxon_signed_rank(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap().p - 0.0625).abs() < 1e-12);
        assert!((wilcoxon_signed_rank(&[1.0, -1.0, 2.0, -2.0]).unwrap().p - 1.0).abs() < 1e-12);
        let large: Vec<f64> =
            (1..=55).map(|i| if [3, 7, 12, 17, 26, 52].contains(&i) { -f64::from(i) } else { f64::from(i) }).collect();
        let w = wilcoxon_signed_rank(&large).expect("a test");
        assert!((w.p - 4.470_187_220_708_843e-8).abs() < 1e-15, "{}", w.p);
        // Zeros dropped, ties at |d| = 1 and 2: every sign pattern over the mean ranks.
        let tied = [0.0, 1.0, -1.0, 1.0, 2.0, 2.0, -2.0, 3.0, 4.0, 0.0, 5.0];
        let w = wilcoxon_signed_rank(&tied).expect("a test");
        assert_eq!(w.n_nonzero, 9);
        assert!((w.p - brute_force_p(&tied)).abs() < 1e-12, "{} against {}", w.p, brute_force_p(&tied));
        for d in [&untied[..], &[3.0, 3.0, -3.0, 1.0, 7.0, 7.0, -0.5, 2.0][..]] {
            assert!((wilcoxon_signed_rank(d).unwrap().p - brute_force_p(d)).abs() < 1e-12);
        }
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]), None, "no difference: no test");
    }

    #[test]
    fn two_runs_get_the_full_t_interval() {
        // Two samples: 95 % half-width = t(1)·s/√2 = 12.706·s/√2, not the normal 1.96.
        let (mean, sd, half) = mean_sd_ci(&[1.0, 3.0]);
        assert_eq!((mean, sd), (2.0, 2f64.sqrt()));
        assert!((half - 12.706_2 * sd / 2f64.sqrt()).abs() < 1e-3, "{half}");
    }
}

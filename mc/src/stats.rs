//! Small statistics used by the consistency tests and the Monte Carlo study.

/// Inverse of the standard normal CDF (Acklam's rational approximation, relative error
/// < 1.2e-9), for `0 < p < 1`.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let low = 0.02425;
    if p < low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -normal_quantile(1.0 - p)
    }
}

/// Quantile `p` of the χ² distribution with `k` degrees of freedom (Wilson–Hilferty; within
/// 0.1 % for k ≥ 30, which is where the tests use it).
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    let z = normal_quantile(p);
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Two-sided 95 % bounds of the mean of `m` independent χ²(n) variables.
pub fn mean_chi2_bounds(n: f64, m: f64) -> (f64, f64) {
    (chi2_quantile(0.025, n * m) / m, chi2_quantile(0.975, n * m) / m)
}

/// Mean, sample standard deviation and the half-width of the 95 % confidence interval of the
/// mean (exact Student t quantile).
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

/// Quantile `p` (0 < p < 1) of Student's t with `dof` > 0 degrees of freedom, solved from the
/// exact CDF by bisection to full double precision (no small-sample approximation: at one
/// degree of freedom the normal-based expansions are off by a quarter).
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0) {
        return f64::NAN;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, dof);
    }
    // Bracket, then halve: the CDF is monotone and the bracket doubles until it holds p.
    let (mut lo, mut hi) = (0.0, 1.0);
    while student_t_cdf(hi, dof) < p {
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
        if student_t_cdf(mid, dof) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// CDF of Student's t: `1 − ½·I_x(ν/2, ½)` with `x = ν/(ν + t²)` for `t ≥ 0`.
pub fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let x = dof / (dof + t * t);
    let tail = 0.5 * regularized_incomplete_beta(x, 0.5 * dof, 0.5);
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The regularised incomplete beta function `I_x(a, b)` (continued fraction, modified Lentz).
fn regularized_incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    // The fraction converges fast for x < (a+1)/(a+b+2); use the symmetry otherwise.
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(x, a, b) / a
    } else {
        1.0 - front * beta_fraction(1.0 - x, b, a) / b
    }
}

fn beta_fraction(x: f64, a: f64, b: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    d = if d.abs() < TINY { TINY } else { d };
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=1000 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        for aa in [m * (b - m) * x / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))] {
            d = 1.0 + aa * d;
            d = if d.abs() < TINY { TINY } else { d };
            c = 1.0 + aa / c;
            c = if c.abs() < TINY { TINY } else { c };
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, nine terms; relative error < 1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x)Γ(1−x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (k, g) in G.iter().enumerate().skip(1) {
        a += g / (x + k as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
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
        // χ²(300): 2.5 % = 253.9, 97.5 % = 349.9 (tables).
        assert!((chi2_quantile(0.025, 300.0) - 253.9).abs() < 0.3);
        assert!((chi2_quantile(0.975, 300.0) - 349.9).abs() < 0.3);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    }

    #[test]
    fn student_t_matches_closed_forms_and_tables() {
        // ν = 1 (Cauchy): t = tan(π(p − ½)); ν = 2: t = (2p − 1)·√(2 / (4p(1 − p))).
        let p = 0.975;
        let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
        let two = (2.0 * p - 1.0) * (2.0 / (4.0 * p * (1.0 - p))).sqrt();
        assert!((student_t975(1.0) - cauchy).abs() < 1e-9, "{}", student_t975(1.0));
        assert!((student_t975(2.0) - two).abs() < 1e-9, "{}", student_t975(2.0));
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
        assert!((student_t_cdf(student_t975(6.0), 6.0) - 0.975).abs() < 1e-12);
        assert!(student_t_quantile(0.0, 3.0).is_nan() && student_t_quantile(0.5, 0.0).is_nan());
    }

    #[test]
    fn two_runs_get_the_full_t_interval() {
        // Two samples: 95 % half-width = t(1)·s/√2 = 12.706·s/√2, not the normal 1.96.
        let (mean, sd, half) = mean_sd_ci(&[1.0, 3.0]);
        assert_eq!((mean, sd), (2.0, 2f64.sqrt()));
        assert!((half - 12.706_2 * sd / 2f64.sqrt()).abs() < 1e-3, "{half}");
    }
}

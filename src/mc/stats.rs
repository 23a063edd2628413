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
/// mean (Student t approximated by the normal quantile with a small-sample correction).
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

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (Cornish–Fisher expansion
/// around the normal quantile; exact to 3 decimals for dof ≥ 3).
pub fn student_t975(dof: f64) -> f64 {
    let z = 1.959_963_984_540_054;
    let z3 = z * z * z;
    let z5 = z3 * z * z;
    let z7 = z5 * z * z;
    z + (z3 + z) / (4.0 * dof)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * dof * dof)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * dof.powi(3))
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
        assert!((student_t975(9.0) - 2.262).abs() < 0.002);
        assert!((student_t975(99.0) - 1.984).abs() < 0.001);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    }
}

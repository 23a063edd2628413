//! `atan2` for the potentials' bearings (Eqs. 42 and 44), as one scalar function and its batched
//! form over slices.
//!
//! Why our own: the engine and every agent process must compute the same bits, and a slice of
//! bearings is evaluated by one branch-free loop that the compiler turns into SIMD (two `f64`
//! per SSE2 lane on baseline x86-64, four with AVX). The scalar and the batched form run the
//! same IEEE operations in the same order, so they return the same bits, and a bearing does not
//! depend on how many neighbours shared its batch.
//!
//! Accuracy (measured by the tests and by `swarm bench`): within 1e-15 rad of libm's `atan2`
//! for finite arguments, well inside the 1e-12 rad the issue asked for.
//!
//! Method: `t = min(|x|,|y|)/max(|x|,|y|)` in [0, 1]; `atan t = atan c + atan((t − c)/(1 + t c))`
//! with `c` the nearest of tan 0, tan(π/8), tan(π/4), which leaves an argument of at most
//! tan(π/16) ≈ 0.199; there the odd Taylor series to z²¹ truncates below 4e-18 rad. The octant
//! and quadrant follow from the signs and from which of |x|, |y| is larger.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_8, PI};

const TAN_PI_16: f64 = 0.198_912_367_379_658;
const TAN_3PI_16: f64 = 0.668_178_637_919_298_9;
const TAN_PI_8: f64 = 0.414_213_562_373_095_05;

/// `atan z` for |z| ≤ tan(π/16): `Σₖ (−1)ᵏ z²ᵏ⁺¹/(2k+1)`, k = 0..10, by Horner in z².
#[inline(always)]
fn atan_reduced(z: f64) -> f64 {
    let z2 = z * z;
    let mut p = -1.0 / 21.0;
    p = p * z2 + 1.0 / 19.0;
    p = p * z2 - 1.0 / 17.0;
    p = p * z2 + 1.0 / 15.0;
    p = p * z2 - 1.0 / 13.0;
    p = p * z2 + 1.0 / 11.0;
    p = p * z2 - 1.0 / 9.0;
    p = p * z2 + 1.0 / 7.0;
    p = p * z2 - 1.0 / 5.0;
    p = p * z2 + 1.0 / 3.0;
    z - z * z2 * p
}

/// Eq. 42's `φ = atan2(Δy, Δx)`: the angle of `(x, y)` in [−π, π], with libm's signs at zero
/// (`atan2(±0, −0) = ±π`, `atan2(±0, +0) = ±0`) and NaN for a NaN argument. Finite arguments
/// only: with both infinite it returns NaN (libm: an odd multiple of π/4).
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let num = if swap { ax } else { ay };
    let den = if swap { ay } else { ax };
    let q = num / den;
    // Both zero: 0/0. Written as a select, not a branch, so that the loop stays vectorisable.
    let t = if den == 0.0 { 0.0 } else { q };
    let (c, atan_c) = if t <= TAN_PI_16 {
        (0.0, 0.0)
    } else if t <= TAN_3PI_16 {
        (TAN_PI_8, FRAC_PI_8)
    } else {
        (1.0, FRAC_PI_4)
    };
    let a = atan_c + atan_reduced((t - c) / (1.0 + t * c));
    let a = if swap { FRAC_PI_2 - a } else { a };
    let a = if x.is_sign_negative() { PI - a } else { a };
    a.copysign(y)
}

/// [`atan2`] of every `(y[i], x[i])` into `out[i]`: the same bits as the scalar calls, computed
/// by a loop the compiler vectorises. Panics if the three slices differ in length.
pub fn atan2_batch(y: &[f64], x: &[f64], out: &mut [f64]) {
    assert!(
        y.len() == x.len() && x.len() == out.len(),
        "atan2_batch: slices of {}, {}, {}",
        y.len(),
        x.len(),
        out.len()
    );
    for ((o, &y), &x) in out.iter_mut().zip(y).zip(x) {
        *o = atan2(y, x);
    }
}

/// The largest `|atan2 − libm|` (rad) over `points` random points, scales 1e-3..1e3, drawn from
/// a fixed ChaCha8 stream (what `swarm bench` and `swarm study` report).
pub fn largest_libm_difference(points: usize) -> f64 {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (mut y, mut x) = (Vec::with_capacity(points), Vec::with_capacity(points));
    for _ in 0..points {
        let s = 10f64.powi(rng.random_range(-3..4));
        y.push(rng.random_range(-1.0..1.0) * s);
        x.push(rng.random_range(-1.0..1.0) * s);
    }
    let mut got = vec![0.0; points];
    atan2_batch(&y, &x, &mut got);
    got.iter().zip(y.iter().zip(&x)).map(|(g, (y, x))| (g - y.atan2(*x)).abs()).fold(0.0, f64::max)
}

/// Which `atan2` the potentials use for their bearings (`control.atan2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Atan2 {
    /// [`atan2`]/[`atan2_batch`] of this module (default).
    #[default]
    Batched,
    /// The platform's libm (`f64::atan2`), what the code used before; kept for A/B checks.
    Libm,
}

impl Atan2 {
    /// `atan2(y, x)` by this choice.
    #[inline]
    pub fn eval(self, y: f64, x: f64) -> f64 {
        match self {
            Atan2::Batched => atan2(y, x),
            Atan2::Libm => y.atan2(x),
        }
    }

    /// Every `atan2(y[i], x[i])` by this choice.
    pub fn eval_batch(self, y: &[f64], x: &[f64], out: &mut [f64]) {
        match self {
            Atan2::Batched => atan2_batch(y, x, out),
            Atan2::Libm => {
                for ((o, &y), &x) in out.iter_mut().zip(y).zip(x) {
                    *o = y.atan2(x);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};

    fn err(a: f64, b: f64) -> f64 {
        (a - b).abs()
    }

    #[test]
    fn agrees_with_libm_to_1e_15_over_a_million_random_points_and_every_octant_edge() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst = 0.0f64;
        for _ in 0..1_000_000 {
            let scale = 10f64.powi(rng.random_range(-6..6));
            let (y, x) = (rng.random_range(-1.0..1.0) * scale, rng.random_range(-1.0..1.0) * scale);
            worst = worst.max(err(atan2(y, x), y.atan2(x)));
        }
        // The reduction boundaries, the diagonals and the axes.
        for k in 0..=64 {
            let a = -PI + k as f64 * PI / 32.0;
            for r in [1e-9, 1.0, 1e6] {
                let (y, x) = (r * a.sin(), r * a.cos());
                for (dy, dx) in [(0.0, 0.0), (1e-17, 0.0), (0.0, 1e-17)] {
                    worst = worst.max(err(atan2(y + dy, x + dx), (y + dy).atan2(x + dx)));
                }
            }
        }
        for t in [TAN_PI_16, TAN_3PI_16, TAN_PI_8, 1.0] {
            for x in [1.0, -1.0] {
                for y in [t, -t, t.next_up(), t.next_down()] {
                    worst = worst.max(err(atan2(y, x), y.atan2(x)));
                    worst = worst.max(err(atan2(x, y), x.atan2(y)));
                }
            }
        }
        assert!(worst <= 1e-15, "worst error {worst:e} rad");
    }

    #[test]
    fn signs_and_zeros_follow_libm() {
        for (y, x) in
            [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)]
        {
            let (a, b): (f64, f64) = (atan2(y, x), y.atan2(x));
            assert_eq!(a.to_bits(), b.to_bits(), "atan2({y}, {x}): {a} against libm {b}");
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
        assert_eq!(atan2(1.0, f64::INFINITY), 0.0);
        assert_eq!(atan2(1.0, f64::NEG_INFINITY), PI);
    }

    proptest! {
        #[test]
        fn the_batch_is_the_scalar_bit_for_bit(pts in proptest::collection::vec((-1e3f64..1e3, -1e3f64..1e3), 0..40)) {
            let (y, x): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
            let mut out = vec![0.0; y.len()];
            atan2_batch(&y, &x, &mut out);
            for i in 0..y.len() {
                prop_assert_eq!(out[i].to_bits(), atan2(y[i], x[i]).to_bits());
            }
        }
    }
}

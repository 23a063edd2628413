//! Angle wrapping. The report needs `α` (Eq. 41) and `β` (Eq. 44) inside one turn so that an
//! MRV never rotates "the long way around".

use std::f64::consts::{PI, TAU};

/// Wraps an angle into the half-open interval (−π, π].
///
/// Used for `α = φ − θ` (Eq. 41), `β = φ − θ − π` (Eq. 44), heading innovations and heading
/// errors. Non-finite input is returned unchanged, so that it is caught where it is checked.
///
/// ```
/// use model::wrap_angle;
/// use std::f64::consts::PI;
/// assert_eq!(wrap_angle(PI), PI);
/// assert_eq!(wrap_angle(-PI), PI);
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    // One turn off (β = b − π of Eq. 44 always is): no division.
    let once = if a > PI { a - TAU } else { a + TAU };
    if once > -PI && once <= PI {
        return once;
    }
    if !a.is_finite() {
        return a;
    }
    let r = a.rem_euclid(TAU); // [0, 2π)
    if r > PI { r - TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn boundaries_map_into_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.0), 0.0);
        assert!((wrap_angle(TAU) - 0.0).abs() < 1e-15);
        assert!((wrap_angle(-TAU - 0.5) + 0.5).abs() < 1e-12);
        // 200° becomes −160°: the report's example of the short way around.
        let a = wrap_angle(200f64.to_radians());
        assert!((a.to_degrees() + 160.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn wrapped_is_in_range_and_equivalent(a in -1.0e4f64..1.0e4) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI && w <= PI);
            prop_assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9);
        }
    }
}

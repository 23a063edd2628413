//! Numbers as a line says them: short, whatever their size.

/// `x` as a refusal or a report says it: its shortest round-trip decimal (`0.4`, `250`) while
/// that is short, and in exponent form otherwise (`1e308`, not three hundred digits; `1e-12`).
pub fn number(x: f64) -> String {
    if x.is_finite() && (x == 0.0 || (1e-4..1e15).contains(&x.abs())) { format!("{x}") } else { format!("{x:e}") }
}

/// `s` with every decimal number in it longer than 20 characters said by [`number`]: for texts
/// built with `{}` of an `f64` that may be absurdly large or small.
pub fn shorten(s: &str) -> String {
    if s.len() <= 20 {
        return s.to_string();
    }
    match s.parse::<f64>() {
        Ok(x) => number(x),
        Err(_) => s.to_string(),
    }
}

/// `n` and its noun, singular for one: `count(1, "tick")` is `1 tick`, `count(2, "tick")`
/// `2 ticks` (nouns of this project take `s`).
pub fn count(n: impl Into<u64>, noun: &str) -> String {
    let n = n.into();
    if n == 1 { format!("1 {noun}") } else { format!("{n} {noun}s") }
}

/// The names of a kind of thing (an enum whose every variant is written to files and lines by
/// one name): `ALL`, `name()`, `from_name()` (a name read back) and `Display`, from one table.
///
/// ```
/// #[derive(Debug, Clone, Copy, PartialEq)]
/// enum Side { Left, Right }
/// model::names!(Side { Left => "left", Right => "right" });
/// assert_eq!(Side::from_name("right"), Some(Side::Right));
/// assert_eq!(Side::Left.to_string(), "left");
/// ```
#[macro_export]
macro_rules! names {
    ($ty:ident { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Every one, in the table's order.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// Its name where a file is written or a line said.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),+
                }
            }

            /// The one named `name` (a recorded one read back), if any.
            pub fn from_name(name: &str) -> Option<Self> {
                Self::ALL.into_iter().find(|v| v.name() == name)
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

/// The longest wait [`duration_s`] gives: 2^32 s (136 years), short enough that `now + it`
/// never overflows an `Instant`.
pub const LONGEST_WAIT: std::time::Duration = std::time::Duration::from_secs(1 << 32);

/// Seconds as a [`std::time::Duration`], saturating: a timeout of 1e308 s is [`LONGEST_WAIT`]
/// (not a panic, and safe to add to `Instant::now()`), a negative or NaN one is zero.
pub fn duration_s(x: f64) -> std::time::Duration {
    if x.is_nan() || x <= 0.0 {
        return std::time::Duration::ZERO;
    }
    std::time::Duration::try_from_secs_f64(x).map_or(LONGEST_WAIT, |d| d.min(LONGEST_WAIT))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_stay_short_and_durations_saturate() {
        assert_eq!(count(1u32, "tick"), "1 tick");
        assert_eq!(count(0u32, "run"), "0 runs");
        assert_eq!(count(40u64, "agent"), "40 agents");
        assert_eq!(number(0.4), "0.4");
        assert_eq!(number(250.0), "250");
        assert_eq!(number(1e308), "1e308");
        assert_eq!(number(-1e20), "-1e20");
        assert_eq!(number(1e-12), "1e-12");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(shorten(&format!("{}", 1e308)), "1e308");
        assert_eq!(shorten("all parked"), "all parked");
        assert_eq!(duration_s(1e308), LONGEST_WAIT);
        assert!(std::time::Instant::now().checked_add(duration_s(f64::INFINITY)).is_some());
        assert_eq!(duration_s(-1.0), std::time::Duration::ZERO);
        assert_eq!(duration_s(f64::NAN), std::time::Duration::ZERO);
        assert_eq!(duration_s(1.5), std::time::Duration::from_millis(1500));
    }
}

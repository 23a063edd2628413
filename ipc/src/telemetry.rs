//! An agent's own values and modes (beyond the report): what a [`Declaration`] says, checked,
//! and the check of the values each command carries. Pure functions, like [`crate::validate`]:
//! the world never trusts what a process wrote, and a bad value is never a reason to freeze an
//! MRV (it is recorded as missing and said once).

use serde::{Deserialize, Serialize};

use crate::layout::snake;
use crate::msg::{
    Command, Declaration, FIRST_DECLARED_MODE, Header, Kind, MAX_DECLARED_MODES, MAX_VALUES, MODE_NAME_BYTES, Mode,
    ModeName, UNIT_BYTES, VALUE_NAME_BYTES, ValueName,
};

/// One declared value: its name (a column of `telemetry.csv`) and its unit (may be empty).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Channel {
    pub name: String,
    pub unit: String,
}

/// What an agent declared, checked: its values in the order its commands carry them, and its
/// own modes (mode [`FIRST_DECLARED_MODE`] + k is `modes[k]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Declared {
    pub values: Vec<Channel>,
    pub modes: Vec<String>,
}

/// Which list of a declaration an entry is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entry {
    Value,
    Mode,
}

impl Entry {
    fn field(self) -> &'static str {
        match self {
            Entry::Value => "values",
            Entry::Mode => "modes",
        }
    }
}

impl std::fmt::Display for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.field())
    }
}

/// Why a declaration is refused: the field, its value and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeclarationError {
    #[error("n_values = {0}: at most {MAX_VALUES} values")]
    TooManyValues(u32),
    #[error("n_modes = {0}: at most {MAX_DECLARED_MODES} modes")]
    TooManyModes(u32),
    #[error("{entry}[{index}].name {name:?}: expected 1 to {max} bytes of a-z, 0-9 and _, starting with a letter")]
    BadName { entry: Entry, index: usize, name: String, max: usize },
    #[error("{entry}[{index}].name {name:?}: {why}")]
    Reserved { entry: Entry, index: usize, name: String, why: &'static str },
    #[error("{entry}[{index}].name {name:?} is also {entry}[{first}]'s: every name once")]
    Duplicate { entry: Entry, index: usize, first: usize, name: String },
    #[error("values[{index}].unit {unit:?}: expected at most {UNIT_BYTES} bytes of printable ASCII without , or \"")]
    BadUnit { index: usize, unit: String },
}

/// `telemetry.csv`'s own columns, which no value may be called.
pub const RESERVED_VALUE_NAMES: [&str; 3] = ["tick", "time", "id"];

/// The text of a NUL-padded field, lossy (for the error that names it).
fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

fn name_ok(name: &str, max: usize) -> bool {
    let b = name.as_bytes();
    !b.is_empty()
        && b.len() <= max
        && b[0].is_ascii_lowercase()
        && b.iter().all(|&c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_')
}

fn unit_ok(unit: &str) -> bool {
    unit.len() <= UNIT_BYTES && unit.bytes().all(|c| (0x20..0x7f).contains(&c) && c != b',' && c != b'"')
}

/// The built-in mode named `name` (`sees_target`, …), if one is.
fn builtin_mode(name: &str) -> bool {
    Mode::VARIANTS.iter().any(|v| snake(v.name) == name)
}

fn fill(dst: &mut [u8], text: &str) {
    dst.fill(0);
    dst[..text.len()].copy_from_slice(text.as_bytes());
}

impl Declared {
    /// A declaration of `values` (`(name, unit)`) and `modes`, checked as the world checks it.
    pub fn new(values: &[(&str, &str)], modes: &[&str]) -> Result<Self, DeclarationError> {
        let d = Self {
            values: values.iter().map(|(n, u)| Channel { name: n.to_string(), unit: u.to_string() }).collect(),
            modes: modes.iter().map(|m| m.to_string()).collect(),
        };
        d.check()?;
        Ok(d)
    }

    /// Whether it declares nothing (an agent without a declaration).
    pub fn is_empty(&self) -> bool {
        self.values.is_empty() && self.modes.is_empty()
    }

    /// Every rule of a declaration; the first broken one.
    pub fn check(&self) -> Result<(), DeclarationError> {
        if self.values.len() > MAX_VALUES {
            return Err(DeclarationError::TooManyValues(self.values.len() as u32));
        }
        if self.modes.len() > MAX_DECLARED_MODES {
            return Err(DeclarationError::TooManyModes(self.modes.len() as u32));
        }
        let names = self.values.iter().map(|c| c.name.as_str());
        check_names(Entry::Value, names, VALUE_NAME_BYTES)?;
        check_names(Entry::Mode, self.modes.iter().map(String::as_str), MODE_NAME_BYTES)?;
        for (index, c) in self.values.iter().enumerate() {
            if RESERVED_VALUE_NAMES.contains(&c.name.as_str()) {
                let why = "tick, time and id are telemetry.csv's own columns";
                return Err(DeclarationError::Reserved { entry: Entry::Value, index, name: c.name.clone(), why });
            }
            if !unit_ok(&c.unit) {
                return Err(DeclarationError::BadUnit { index, unit: c.unit.clone() });
            }
        }
        for (index, m) in self.modes.iter().enumerate() {
            if builtin_mode(m) {
                let why = "a built-in mode's name (sees_target, follows_beacon, …)";
                return Err(DeclarationError::Reserved { entry: Entry::Mode, index, name: m.clone(), why });
            }
        }
        Ok(())
    }

    /// The declaration a [`Kind::Declare`] sample carries, checked.
    pub fn from_wire(d: &Declaration) -> Result<Self, DeclarationError> {
        if d.n_values as usize > MAX_VALUES {
            return Err(DeclarationError::TooManyValues(d.n_values));
        }
        if d.n_modes as usize > MAX_DECLARED_MODES {
            return Err(DeclarationError::TooManyModes(d.n_modes));
        }
        let out = Self {
            values: d.values[..d.n_values as usize]
                .iter()
                .map(|v| Channel { name: text_of(&v.name), unit: text_of(&v.unit) })
                .collect(),
            modes: d.modes[..d.n_modes as usize].iter().map(|m| text_of(&m.name)).collect(),
        };
        out.check()?;
        Ok(out)
    }

    /// The wire form, under `header` (whose `kind` becomes [`Kind::Declare`]). Only a checked
    /// declaration fits its fields.
    pub fn to_wire(&self, header: Header) -> Declaration {
        let mut d = Declaration { header: Header { kind: Kind::Declare as u32, ..header }, ..Declaration::default() };
        d.n_values = self.values.len().min(MAX_VALUES) as u32;
        d.n_modes = self.modes.len().min(MAX_DECLARED_MODES) as u32;
        for (w, c) in d.values.iter_mut().zip(&self.values) {
            *w = ValueName::default();
            fill(&mut w.name, &c.name[..c.name.len().min(VALUE_NAME_BYTES)]);
            fill(&mut w.unit, &c.unit[..c.unit.len().min(UNIT_BYTES)]);
        }
        for (w, m) in d.modes.iter_mut().zip(&self.modes) {
            *w = ModeName::default();
            fill(&mut w.name, &m[..m.len().min(MODE_NAME_BYTES)]);
        }
        d
    }

    /// The [`Command::mode`] of declared mode `name`.
    pub fn mode(&self, name: &str) -> Option<u8> {
        self.modes.iter().position(|m| m == name).map(|k| FIRST_DECLARED_MODE + k as u8)
    }

    /// The name of declared mode value `mode`, if it is one of these.
    pub fn mode_name(&self, mode: u8) -> Option<&str> {
        let k = mode.checked_sub(FIRST_DECLARED_MODE)? as usize;
        self.modes.get(k).map(String::as_str)
    }

    /// The position of value `name` in the commands.
    pub fn value_index(&self, name: &str) -> Option<usize> {
        self.values.iter().position(|c| c.name == name)
    }
}

fn check_names<'a>(entry: Entry, names: impl Iterator<Item = &'a str>, max: usize) -> Result<(), DeclarationError> {
    let mut seen: Vec<&str> = Vec::new();
    for (index, name) in names.enumerate() {
        if !name_ok(name, max) {
            return Err(DeclarationError::BadName { entry, index, name: name.to_string(), max });
        }
        if let Some(first) = seen.iter().position(|s| *s == name) {
            return Err(DeclarationError::Duplicate { entry, index, first, name: name.to_string() });
        }
        seen.push(name);
    }
    Ok(())
}

/// What was wrong with the values of one command; the command itself stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValueDefect {
    /// `n_values` is not the declared count: the tick's values are all missing.
    Count { carried: u32, declared: usize },
    /// A value is infinite: it is missing (NaN is "none this tick" and is no defect).
    Infinite { index: usize, value: f64 },
}

impl ValueDefect {
    /// The defect in words, naming the field, the channel and what was expected.
    pub fn said(&self, declared: Option<&Declared>) -> String {
        match *self {
            ValueDefect::Count { carried, declared: 0 } => {
                format!("n_values = {carried}, but it declared no values (a Declare before its hello)")
            }
            ValueDefect::Count { carried, declared: n } => {
                format!("n_values = {carried}, but it declared {n} value{}", if n == 1 { "" } else { "s" })
            }
            ValueDefect::Infinite { index, value } => {
                let name = declared.and_then(|d| d.values.get(index)).map_or("?", |c| c.name.as_str());
                format!("values[{index}] ({name}) = {value}: expected a finite number or NaN (none this tick)")
            }
        }
    }
}

/// Makes `c`'s values what the record keeps: exactly the declared count, each finite or NaN
/// (missing). Returns the first defect it repaired.
pub fn sanitise_values(declared: Option<&Declared>, c: &mut Command) -> Option<ValueDefect> {
    let n = declared.map_or(0, |d| d.values.len());
    if c.n_values as usize != n {
        let defect = ValueDefect::Count { carried: c.n_values, declared: n };
        c.clear_values(n);
        return Some(defect);
    }
    let mut first = None;
    for (index, v) in c.values[..n].iter_mut().enumerate() {
        if v.is_infinite() {
            first.get_or_insert(ValueDefect::Infinite { index, value: *v });
            *v = f64::NAN;
        }
    }
    first
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relay() -> Declared {
        Declared::new(&[("hops", ""), ("target_x", "m"), ("target_y", "m")], &["follows_relay"]).unwrap()
    }

    #[test]
    fn a_declaration_survives_the_wire_and_names_its_modes() {
        let d = relay();
        let h = Header { run_token: 7, sender: 3, ..Header::default() };
        let wire = d.to_wire(h);
        assert_eq!(wire.header.kind, Kind::Declare as u32);
        let back = Declaration::of_command(&wire.as_command());
        assert_eq!(Declared::from_wire(&back), Ok(d.clone()));
        assert_eq!(d.mode("follows_relay"), Some(FIRST_DECLARED_MODE));
        assert_eq!(d.mode_name(FIRST_DECLARED_MODE), Some("follows_relay"));
        assert_eq!(d.mode_name(FIRST_DECLARED_MODE + 1), None);
        assert_eq!(d.mode_name(1), None);
        assert_eq!(d.value_index("target_y"), Some(2));
    }

    #[test]
    fn each_broken_rule_names_the_entry_and_what_was_expected() {
        let bad = |v: &[(&str, &str)], m: &[&str]| Declared::new(v, m).unwrap_err().to_string();
        assert!(bad(&[("Hops", "")], &[]).starts_with("values[0].name \"Hops\": expected 1 to 24 bytes"));
        assert!(bad(&[("a", ""), ("", "")], &[]).starts_with("values[1].name \"\""));
        assert!(bad(&[("x".repeat(25).as_str(), "")], &[]).contains("expected 1 to 24 bytes"));
        assert_eq!(bad(&[("a", ""), ("a", "")], &[]), "values[1].name \"a\" is also values[0]'s: every name once");
        assert!(bad(&[("time", "s")], &[]).contains("telemetry.csv's own columns"));
        assert!(bad(&[("v", "m,s")], &[]).starts_with("values[0].unit \"m,s\""));
        assert!(bad(&[("v", "furlong/s")], &[]).starts_with("values[0].unit"));
        assert!(bad(&[], &["blind"]).contains("a built-in mode's name"));
        assert!(bad(&[], &["a_mode_name_too_long"]).starts_with("modes[0].name"));
        let many: Vec<(String, &str)> = (0..17).map(|k| (format!("v{k}"), "")).collect();
        let many: Vec<(&str, &str)> = many.iter().map(|(n, u)| (n.as_str(), *u)).collect();
        assert_eq!(bad(&many, &[]), "n_values = 17: at most 16 values");
        let mut wire = relay().to_wire(Header::default());
        wire.n_modes = 9;
        assert_eq!(Declared::from_wire(&wire), Err(DeclarationError::TooManyModes(9)));
        wire.n_modes = 1;
        wire.values[1].name[0] = 0xff;
        assert!(matches!(Declared::from_wire(&wire), Err(DeclarationError::BadName { index: 1, .. })));
    }

    #[test]
    fn bad_values_are_missing_and_the_command_stands() {
        let d = relay();
        let mut c = Command::default();
        c.clear_values(3);
        c.set_value(0, 2.0);
        c.set_value(2, f64::INFINITY);
        let rates = c.track_rates;
        let defect = sanitise_values(Some(&d), &mut c);
        assert_eq!(defect, Some(ValueDefect::Infinite { index: 2, value: f64::INFINITY }));
        assert!(defect.unwrap().said(Some(&d)).starts_with("values[2] (target_y) = inf: expected a finite number"));
        assert_eq!(c.values()[0], 2.0);
        assert!(c.values()[1].is_nan() && c.values()[2].is_nan());
        assert_eq!(c.track_rates, rates);
        c.n_values = 5;
        assert_eq!(sanitise_values(Some(&d), &mut c), Some(ValueDefect::Count { carried: 5, declared: 3 }));
        assert_eq!(c.values().len(), 3);
        assert!(c.values().iter().all(|v| v.is_nan()));
        assert_eq!(sanitise_values(Some(&d), &mut c), None);
        c.n_values = 2;
        assert_eq!(sanitise_values(None, &mut c), Some(ValueDefect::Count { carried: 2, declared: 0 }));
        assert_eq!(c.n_values, 0);
        assert_eq!(sanitise_values(None, &mut Command::default()), None);
    }

    #[test]
    fn set_value_grows_the_count_and_fills_the_gap_with_nan() {
        let mut c = Command::default();
        c.set_value(2, 1.5);
        assert_eq!(c.n_values, 3);
        assert!(c.values[0].is_nan() && c.values[1].is_nan());
        assert_eq!(c.values[2], 1.5);
        c.set_value(0, -1.0);
        assert_eq!(c.n_values, 3);
        c.set_value(MAX_VALUES, 9.0);
        assert_eq!(c.n_values, 3);
    }
}

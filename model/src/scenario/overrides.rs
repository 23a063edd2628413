//! Reading a scenario from TOML text and applying `key=value` overrides by dotted path.
//!
//! Overrides act on the full table (the file with every default filled in), so a key that the
//! file leaves out can still be set, while a misspelt key is refused with the keys that exist.

use serde::Deserialize;

use super::error::ScenarioError;
use super::schema::Scenario;

/// One `key=value` override: from `--set`, or from a scenario variant.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path, e.g. `control.k1` or `swarm.mrvs.0.x`.
    pub key: String,
    /// The value, parsed as a TOML value (bare words become strings).
    pub value: toml::Value,
    /// The value as the user wrote it (used when a string is expected).
    pub raw: String,
    /// Where it came from, for messages: `--set control.k1=3` or `variant `x``.
    pub origin: String,
}

/// Parses one `--set key=value` flag.
pub fn parse_set_flag(flag: &str) -> Result<Override, ScenarioError> {
    let (key, raw) = flag.split_once('=').ok_or_else(|| ScenarioError::SetSyntax { flag: flag.to_string() })?;
    let key = key.trim();
    if key.is_empty() {
        return Err(ScenarioError::SetSyntax { flag: flag.to_string() });
    }
    let raw = raw.trim();
    Ok(Override {
        key: key.to_string(),
        value: parse_value(raw),
        raw: raw.to_string(),
        origin: format!("--set {flag}"),
    })
}

fn parse_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

/// Scenario text as it was written (a recording's header, a study's condition, a built-in),
/// without overrides or validation. Every crate reads TOML scenarios through here, so that the
/// scenario's deserialisation (large generic code) is compiled once, in this crate.
pub fn from_toml(text: &str) -> Result<Scenario, toml::de::Error> {
    toml::from_str(text)
}

/// Parses scenario text (named `origin` in messages), applies `overrides` in order and
/// validates the result.
pub fn parse(text: &str, origin: &str, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
    let scenario = from_toml(text).map_err(|e| syntax_error(text, origin, &e))?;
    let scenario = apply_overrides(&scenario, overrides)?;
    scenario.validate(origin)?;
    Ok(scenario)
}

/// Applies overrides to a scenario (without validating).
pub fn apply_overrides(base: &Scenario, overrides: &[Override]) -> Result<Scenario, ScenarioError> {
    if overrides.is_empty() {
        return Ok(base.clone());
    }
    let mut table = to_table(base, &base.name)?;
    let mut out = base.clone();
    for ov in overrides {
        set_path(&mut table, ov)?;
        // Deserialise after each override so that a bad value is blamed on its own flag.
        out = Scenario::deserialize(toml::Value::Table(table.clone()))
            .map_err(|e| ScenarioError::Schema { origin: ov.origin.clone(), message: e.message().to_string() })?;
    }
    Ok(out)
}

impl Scenario {
    /// The names of this scenario's variants.
    pub fn variant_names(&self) -> Vec<String> {
        self.variants.iter().map(|v| v.name.clone()).collect()
    }

    /// Resolves variant `name`: its keys set on top of this scenario, validated. The result has
    /// no variants of its own.
    pub fn variant(&self, name: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let v = self.variants.iter().find(|v| v.name == name).ok_or_else(|| ScenarioError::UnknownVariant {
            origin: origin.to_string(),
            name: name.to_string(),
            known: self.variant_names().join(", "),
        })?;
        let overrides: Vec<Override> = v
            .set
            .iter()
            .map(|(k, val)| Override {
                key: k.clone(),
                value: val.clone(),
                raw: val.to_string(),
                origin: format!("{origin}: variant `{name}`"),
            })
            .collect();
        let mut out = apply_overrides(self, &overrides)?;
        out.variants.clear();
        out.validate(&format!("{origin}: variant `{name}`"))?;
        Ok(out)
    }
}

/// The scenario as TOML text: what `run.bin`'s header and the run spec carry, and what
/// [`parse`] reads back to the same scenario.
pub fn to_toml(s: &Scenario) -> Result<String, ScenarioError> {
    toml::to_string(s).map_err(|e| ScenarioError::Schema {
        origin: s.name.clone(),
        message: format!("the scenario could not be written as TOML: {e}"),
    })
}

fn to_table(s: &Scenario, origin: &str) -> Result<toml::Table, ScenarioError> {
    // An error, not an empty table: overrides applied to nothing would validate as defaults.
    toml::Table::try_from(s).map_err(|e| ScenarioError::Schema {
        origin: origin.to_string(),
        message: format!("the scenario could not be written as a TOML table: {e}"),
    })
}

fn kind(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "true or false",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// Keys that are absent from a scenario written as TOML until they are set (TOML has no null):
/// `--set` may still set them, as a number.
const UNSET_BY_DEFAULT: [&str; 1] = ["comms.range"];

/// Keys that take values of more than one TOML type (serde checks the value itself).
const EITHER_TYPE: [&str; 1] = ["control.cooperation"];

fn set_path(table: &mut toml::Table, ov: &Override) -> Result<(), ScenarioError> {
    let segments: Vec<&str> = ov.key.split('.').collect();
    if let (true, [parent, leaf]) = (UNSET_BY_DEFAULT.contains(&ov.key.as_str()), segments.as_slice())
        && let Some(toml::Value::Table(t)) = table.get_mut(*parent)
        && !t.contains_key(*leaf)
    {
        t.insert(leaf.to_string(), toml::Value::Float(0.0));
    }
    let unknown = |hint: String| ScenarioError::UnknownKey { origin: ov.origin.clone(), key: ov.key.clone(), hint };
    let mut slot: &mut toml::Value = {
        let first = segments[0];
        if !table.contains_key(first) {
            return Err(unknown(known_keys(table)));
        }
        table.get_mut(first).ok_or_else(|| unknown(String::new()))?
    };
    for seg in &segments[1..] {
        slot = match slot {
            toml::Value::Table(t) => {
                if !t.contains_key(*seg) {
                    return Err(unknown(known_keys(t)));
                }
                t.get_mut(*seg).ok_or_else(|| unknown(String::new()))?
            }
            toml::Value::Array(a) => {
                let len = a.len();
                let idx: usize =
                    seg.parse().map_err(|_| unknown(format!(" (`{seg}` must be an index below {len})")))?;
                a.get_mut(idx).ok_or_else(|| unknown(format!(" (index {idx}: the array has {len} entries)")))?
            }
            _ => return Err(unknown(format!(" (`{seg}`: its parent is not a table)"))),
        };
    }
    let new = coerce(slot, ov)?;
    *slot = new;
    Ok(())
}

fn coerce(old: &toml::Value, ov: &Override) -> Result<toml::Value, ScenarioError> {
    use toml::Value as V;
    let mismatch = || ScenarioError::SetType {
        origin: ov.origin.clone(),
        key: ov.key.clone(),
        expected: kind(old).to_string(),
        got: format!("{} `{}`", kind(&ov.value), ov.raw),
    };
    if EITHER_TYPE.contains(&ov.key.as_str()) {
        return Ok(ov.value.clone());
    }
    Ok(match (old, &ov.value) {
        (V::Float(_), V::Integer(i)) => V::Float(*i as f64),
        (V::String(_), V::String(_)) => ov.value.clone(),
        // A string field given something that parsed as another type: keep the text.
        (V::String(_), _) => V::String(ov.raw.clone()),
        (V::Table(_), V::Table(_)) | (V::Array(_), V::Array(_)) => ov.value.clone(),
        (o, n) if std::mem::discriminant(o) == std::mem::discriminant(n) => ov.value.clone(),
        _ => return Err(mismatch()),
    })
}

fn known_keys(t: &toml::Table) -> String {
    let keys: Vec<&str> = t.keys().map(String::as_str).collect();
    format!(" (known here: {})", keys.join(", "))
}

fn syntax_error(text: &str, origin: &str, e: &toml::de::Error) -> ScenarioError {
    let message = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            ScenarioError::Syntax { origin: origin.to_string(), line, column, message }
        }
        None => ScenarioError::Schema { origin: origin.to_string(), message },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Measurement;

    fn set(flag: &str) -> Override {
        parse_set_flag(flag).expect("flag parses")
    }

    #[test]
    fn overrides_reach_defaulted_keys_and_coerce_integers() {
        let s = parse("name = \"t\"\n", "t.toml", &[set("dt=1"), set("measurement=partial"), set("control.k1=4.5")])
            .expect("valid");
        assert_eq!(s.dt, 1.0);
        assert_eq!(s.measurement, Measurement::Partial);
        assert_eq!(s.control.k1, 4.5);
    }

    #[test]
    fn unknown_key_names_the_known_ones() {
        let e = parse("", "t.toml", &[set("control.k9=1")]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("unknown key `control.k9`"), "{msg}");
        assert!(msg.contains("k1"), "{msg}");
    }

    #[test]
    fn mistyped_value_is_refused_by_flag() {
        let e = parse("", "t.toml", &[set("dt=fast")]).unwrap_err();
        assert!(e.to_string().contains("--set dt=fast"), "{e}");
        assert!(e.to_string().contains("expects a number"), "{e}");
        let e = parse("", "t.toml", &[set("measurement=parial")]).unwrap_err();
        assert!(e.to_string().contains("parial"), "{e}");
    }

    #[test]
    fn syntax_errors_carry_line_and_column() {
        let e = parse("name = \"x\"\ndt = \n", "bad.toml", &[]).unwrap_err();
        match e {
            ScenarioError::Syntax { line, origin, .. } => {
                assert_eq!(line, 2);
                assert_eq!(origin, "bad.toml");
            }
            other => panic!("unexpected {other:?}"),
        }
        let e = parse("[control]\nk7 = 1\n", "bad.toml", &[]).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(e.to_string().contains("k7"), "{e}");
    }

    #[test]
    fn array_elements_are_addressable() {
        let text = "[swarm]\ncount = 0\nmrvs = [{ x = 1.0, y = 2.0 }]\n";
        let s = parse(text, "t.toml", &[set("swarm.mrvs.0.x=7")]).expect("valid");
        assert_eq!(s.swarm.mrvs[0].x, 7.0);
        assert!(parse(text, "t.toml", &[set("swarm.mrvs.3.x=7")]).is_err());
    }

    #[test]
    fn variants_resolve_and_unknown_variant_is_named() {
        let text = "[[variants]]\nname = \"off\"\nset = { \"control.cooperation\" = false }\n";
        let s = parse(text, "t.toml", &[]).expect("valid");
        let off = s.variant("off", "t.toml").expect("variant");
        assert_eq!(off.control.cooperation, crate::scenario::Cooperation::None);
        assert!(off.variants.is_empty());
        assert!(s.variant("on", "t.toml").unwrap_err().to_string().contains("off"));
    }
}

#[cfg(test)]
mod fuzz {
    use super::*;
    use proptest::prelude::*;

    /// Fragments that make most generated texts valid TOML with scenario keys, so the fuzzer
    /// reaches deep into deserialisation and validation rather than failing at the first byte.
    fn fragment() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("dt = ".to_string()),
            Just("[control]\n".to_string()),
            Just("[swarm]\ncount = ".to_string()),
            Just("mrvs = [{ x = 1.0, y = ".to_string()),
            Just("measurement = \"partial\"\n".to_string()),
            Just("[[variants]]\nname = \"a\"\nset = { \"control.k1\" = ".to_string()),
            Just("nan\n".to_string()),
            Just("-1e308\n".to_string()),
            Just("1\n".to_string()),
            Just("\"x\"\n".to_string()),
            "[ -~\n]{0,12}",
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn arbitrary_text_and_overrides_never_panic_and_accepted_scenarios_are_valid(
            parts in prop::collection::vec(fragment(), 0..8),
            sets in prop::collection::vec(("[a-z_.0-9]{1,24}", "[ -~]{0,16}"), 0..4),
        ) {
            let text: String = parts.concat();
            let overrides: Vec<Override> = sets
                .iter()
                .filter_map(|(k, v)| parse_set_flag(&format!("{k}={v}")).ok())
                .collect();
            if let Ok(s) = parse(&text, "fuzz.toml", &overrides) {
                prop_assert!(s.validate("again").is_ok());
                prop_assert!(s.dt > 0.0 && s.dt.is_finite());
                for v in s.variant_names() {
                    let _ = s.variant(&v, "fuzz.toml");
                }
            }
        }
    }
}

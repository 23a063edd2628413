//! Where scenarios come from: the built-ins in `scenarios/` (compiled in), TOML files,
//! `--set`, `--seed`, `--noise`, `--initial` and `--variant`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use model::Scenario;
use model::initial::{apply_initial_rows, parse_initial_csv};
use model::scenario::{Override, parse, parse_set_flag};

use base::errors::bad_input;

/// The built-in scenarios, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("fig10", include_str!("../../scenarios/fig10.toml")),
    ("fig2", include_str!("../../scenarios/fig2.toml")),
    ("fig3", include_str!("../../scenarios/fig3.toml")),
    ("fig8", include_str!("../../scenarios/fig8.toml")),
    ("swarm_partial", include_str!("../../scenarios/swarm_partial.toml")),
    ("swarm10k", include_str!("../../scenarios/swarm10k.toml")),
    ("relay", include_str!("../../scenarios/relay.toml")),
];

/// The scenario used when none is named.
pub const DEFAULT: &str = "fig10";

/// What to load: a scenario and the changes asked for it. The command line's `ScenarioArgs`
/// converts to this; the names of the fields are its flags, which the errors quote.
#[derive(Debug, Clone, Default)]
pub struct ScenarioRequest {
    /// A built-in name or a TOML file; `None` is [`DEFAULT`].
    pub scenario: Option<String>,
    /// `--seed`: replaces the scenario's `seed`.
    pub seed: Option<u64>,
    /// `--set KEY=VALUE` overrides, in order.
    pub set: Vec<String>,
    /// `--noise on|off`: `noise.enabled`.
    pub noise: Option<bool>,
    /// `--initial FILE.csv`: starting states that replace the scenario's swarm.
    pub initial: Option<PathBuf>,
    /// `--variant`: only this variant.
    pub variant: Option<String>,
}

impl ScenarioRequest {
    /// A built-in scenario with `--set` overrides, all its variants or one.
    pub fn builtin(name: &str, variant: Option<&str>, set: &[String]) -> Self {
        Self { scenario: Some(name.into()), set: set.to_vec(), variant: variant.map(String::from), ..Self::default() }
    }
}

/// A scenario resolved from the command line.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Where it came from, for messages (`fig10` or the path).
    pub origin: String,
    /// After overrides, before variants.
    pub base: Scenario,
    /// The runs to do: one per selected variant, or one unnamed run.
    pub runs: Vec<(Option<String>, Scenario)>,
}

impl Loaded {
    /// True when several variants are run (each gets a sub-folder and they are compared).
    pub fn has_variants(&self) -> bool {
        self.runs.len() > 1
    }
}

/// Reads the scenario text of a built-in name or a file.
pub fn scenario_text(name: &str) -> Result<(String, String)> {
    if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name) {
        return Ok((name.to_string(), text.to_string()));
    }
    let path = Path::new(name);
    if path.extension().is_some_and(|e| e == "toml") || path.exists() {
        let text =
            std::fs::read_to_string(path).map_err(|e| bad_input(format!("scenario file {}: {e}", path.display())))?;
        return Ok((path.display().to_string(), text));
    }
    let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
    Err(bad_input(format!("unknown scenario `{name}`: not a built-in ({}) and no such file", names.join(", "))))
}

/// Resolves `args` into the runs to do.
pub fn load(args: &ScenarioRequest) -> Result<Loaded> {
    let name = args.scenario.as_deref().unwrap_or(DEFAULT);
    let (origin, text) = scenario_text(name)?;
    let mut overrides: Vec<Override> = args.set.iter().map(|f| parse_set_flag(f)).collect::<Result<_, _>>()?;
    if let Some(seed) = args.seed {
        if i64::try_from(seed).is_err() {
            // The seed travels in the scenario's TOML (files, run spec, recordings), whose
            // integers are signed 64-bit.
            return Err(bad_input(format!(
                "--seed {seed}: out of range; seeds are 0 to {} (a TOML integer)",
                i64::MAX
            )));
        }
        overrides.push(parse_set_flag(&format!("seed={seed}"))?);
    }
    if let Some(on) = args.noise {
        overrides.push(parse_set_flag(&format!("noise.enabled={on}"))?);
    }
    let mut base = parse(&text, &origin, &overrides)?;
    if let Some(csv) = &args.initial {
        let body = std::fs::read_to_string(csv).map_err(|e| bad_input(format!("--initial {}: {e}", csv.display())))?;
        let rows = parse_initial_csv(&body, &csv.display().to_string())?;
        apply_initial_rows(&mut base, &rows);
        base.validate(&format!("{origin} with --initial {}", csv.display()))?;
    }
    let runs = resolve_variants(&base, &origin, args.variant.as_deref())?;
    warn_overridden_sets(&base, &overrides[..args.set.len()], &runs);
    Ok(Loaded { origin, base, runs })
}

/// A `--set` of a key that a chosen variant sets too is overridden by the variant (variants are
/// applied after `--set`): said once per key and variant, so that `swarm run fig10 --set
/// control.cooperation=relay` does not quietly run the beacon.
fn warn_overridden_sets(base: &Scenario, sets: &[Override], runs: &[(Option<String>, Scenario)]) {
    for (name, _) in runs {
        let Some(v) = name.as_deref().and_then(|n| base.variants.iter().find(|v| v.name == n)) else { continue };
        for ov in sets.iter().filter(|ov| v.set.contains_key(&ov.key)) {
            tracing::warn!(
                "{}: variant `{}` sets {} too, and a variant is applied after --set: the variant's value is used (choose another variant, or a scenario file without it)",
                ov.origin,
                v.name,
                ov.key
            );
        }
    }
}

/// Expands a scenario into its runs: every variant, one named variant, or itself.
pub fn resolve_variants(base: &Scenario, origin: &str, only: Option<&str>) -> Result<Vec<(Option<String>, Scenario)>> {
    match only {
        Some(v) => Ok(vec![(Some(v.to_string()), base.variant(v, origin)?)]),
        None if base.variants.is_empty() => Ok(vec![(None, base.clone())]),
        None => base
            .variant_names()
            .into_iter()
            .map(|v| base.variant(&v, origin).map(|s| (Some(v), s)).context("resolving variants"))
            .collect(),
    }
}

/// The resolved scenario as TOML text (what agents and recordings carry). An error rather than
/// an empty text: an empty scenario would be hashed and shipped to every agent.
/// Built-in scenario `name` (its `variant`, or all of them) with `--set` overrides: the runs it
/// makes, each with its variant's name. The one loader of a built-in by name in code.
pub fn builtin(name: &str, variant: Option<&str>, set: &[String]) -> Result<Vec<(Option<String>, Scenario)>> {
    Ok(load(&ScenarioRequest::builtin(name, variant, set))?.runs)
}

pub use model::scenario::to_toml;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_parses_and_validates() {
        for (name, _) in BUILTIN {
            let l = load(&ScenarioRequest::builtin(name, None, &[])).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert!(!l.runs.is_empty());
            // The resolved TOML parses back to the same scenario.
            for (_, s) in &l.runs {
                let back = parse(&to_toml(s).expect("toml"), name, &[]).expect("round trip");
                assert_eq!(&back, s);
            }
        }
    }
}

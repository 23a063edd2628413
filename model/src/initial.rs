//! Initial conditions: true starting states and each filter's initial estimate and covariance,
//! drawn from the scenario and its seed, or read from a CSV file (the role of the report's
//! `data` input file).

use std::f64::consts::PI;

use crate::rng::{Stream, gaussian, stream_rng, uniform};
use crate::scenario::{InitialEstimate, MrvSpec, Scenario};
use crate::types::Pose;

/// One MRV at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrvStart {
    /// True pose `p(0)`.
    pub pose: Pose,
    /// Parked MRVs never move and run no agent.
    pub parked: bool,
    /// The filter's initial estimate `p̂(0)`.
    pub estimate: Pose,
    /// Diagonal of the filter's initial covariance `P₀`.
    pub covariance: [f64; 3],
}

/// The whole swarm at t = 0, indexed by MRV id.
#[derive(Debug, Clone, PartialEq)]
pub struct InitialConditions {
    pub mrvs: Vec<MrvStart>,
}

impl InitialConditions {
    /// Draws the starting states of `s` from its seed: listed MRVs first, then `swarm.count`
    /// random ones with positions `N(0, σ²)` per axis (Fig. 10: σ = 100) and headings uniform in
    /// (−π, π] (the report does not say).
    pub fn generate(s: &Scenario) -> Self {
        let mut rng = stream_rng(s.seed, Stream::InitialStates);
        let mut poses: Vec<(Pose, bool)> =
            s.swarm.mrvs.iter().map(|m| (Pose::new(m.x, m.y, m.theta), m.parked)).collect();
        for _ in 0..s.swarm.count {
            let x = gaussian(&mut rng, s.swarm.position_sigma);
            let y = gaussian(&mut rng, s.swarm.position_sigma);
            let u = uniform(&mut rng);
            let theta = if s.swarm.random_heading { PI - 2.0 * PI * u } else { s.swarm.heading };
            poses.push((Pose::new(x, y, theta), false));
        }
        let mut est_rng = stream_rng(s.seed, Stream::InitialEstimates);
        let e = &s.estimator;
        let scale = if s.noise.enabled { 1.0 } else { 0.0 };
        let mrvs = poses
            .into_iter()
            .map(|(pose, parked)| {
                let estimate = match e.initial {
                    InitialEstimate::Zero => Pose::zeros(),
                    InitialEstimate::Truth => pose,
                    InitialEstimate::Perturbed => {
                        let d = Pose::new(
                            gaussian(&mut est_rng, e.initial_sigma[0] * scale),
                            gaussian(&mut est_rng, e.initial_sigma[1] * scale),
                            gaussian(&mut est_rng, e.initial_sigma[2] * scale),
                        );
                        pose + d
                    }
                };
                MrvStart { pose, parked, estimate, covariance: e.p0 }
            })
            .collect();
        Self { mrvs }
    }
}

/// One row of an initial-state CSV file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialRow {
    pub id: usize,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub parked: bool,
}

/// Why an initial-state CSV file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitialError {
    #[error("{origin}: line {line}: {message}")]
    Line { origin: String, line: usize, message: String },
    #[error("{origin}: {message}")]
    File { origin: String, message: String },
}

/// Parses `id,x,y,theta[,parked]` rows (header optional, `#` comments allowed). Ids must be
/// `0..n` with each exactly once; `parked` is `0`/`1`/`true`/`false`.
pub fn parse_initial_csv(text: &str, origin: &str) -> Result<Vec<InitialRow>, InitialError> {
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if rows.is_empty() && fields.first().is_some_and(|f| f.eq_ignore_ascii_case("id")) {
            continue;
        }
        let err = |message: String| InitialError::Line { origin: origin.to_string(), line, message };
        if !(4..=5).contains(&fields.len()) {
            return Err(err(format!("expected 4 or 5 fields id,x,y,theta[,parked], found {}", fields.len())));
        }
        let id: usize = fields[0].parse().map_err(|_| err(format!("id `{}`: expected an integer ≥ 0", fields[0])))?;
        let num = |name: &str, f: &str| -> Result<f64, InitialError> {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(err(format!("{name} `{f}`: expected a finite number"))),
            }
        };
        let parked = match fields.get(4).copied() {
            None | Some("0") | Some("false") | Some("") => false,
            Some("1") | Some("true") => true,
            Some(other) => {
                return Err(err(format!("parked `{other}`: expected 0, 1, true or false")));
            }
        };
        rows.push(InitialRow {
            id,
            x: num("x", fields[1])?,
            y: num("y", fields[2])?,
            theta: num("theta", fields[3])?,
            parked,
        });
    }
    if rows.is_empty() {
        return Err(InitialError::File {
            origin: origin.to_string(),
            message: "no rows (expected id,x,y,theta)".into(),
        });
    }
    let mut seen = vec![false; rows.len()];
    for r in &rows {
        match seen.get_mut(r.id) {
            Some(s) if !*s => *s = true,
            Some(_) => {
                return Err(InitialError::File {
                    origin: origin.to_string(),
                    message: format!("id {} appears twice", r.id),
                });
            }
            None => {
                return Err(InitialError::File {
                    origin: origin.to_string(),
                    message: format!("id {} out of range: ids must be 0..{} for {} rows", r.id, rows.len(), rows.len()),
                });
            }
        }
    }
    rows.sort_by_key(|r| r.id);
    Ok(rows)
}

/// Makes the CSV rows the scenario's swarm: they become the listed MRVs and no random ones are
/// drawn, so the resolved scenario alone describes the run.
pub fn apply_initial_rows(s: &mut Scenario, rows: &[InitialRow]) {
    s.swarm.mrvs = rows.iter().map(|r| MrvSpec { x: r.x, y: r.y, theta: r.theta, parked: r.parked }).collect();
    s.swarm.count = 0;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_parse_with_and_without_header() {
        let rows = parse_initial_csv("id,x,y,theta\n1,2,3,0.5\n0,-1,4,0\n", "s.csv").expect("valid");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].id, 0);
        assert_eq!(rows[1].x, 2.0);
        let rows = parse_initial_csv("0,1,1,0,1\n", "s.csv").expect("valid");
        assert!(rows[0].parked);
    }

    #[test]
    fn malformed_csv_names_the_line() {
        let e = parse_initial_csv("id,x,y,theta\n0,1,2,3\n1,1,abc,3\n", "s.csv").unwrap_err();
        assert_eq!(e.to_string(), "s.csv: line 3: y `abc`: expected a finite number");
        let e = parse_initial_csv("0,1,2,3\n0,1,2,3\n", "s.csv").unwrap_err();
        assert!(e.to_string().contains("twice"));
        let e = parse_initial_csv("0,1,2\n", "s.csv").unwrap_err();
        assert!(e.to_string().contains("line 1"));
        let e = parse_initial_csv("5,1,2,3\n", "s.csv").unwrap_err();
        assert!(e.to_string().contains("out of range"));
    }

    #[test]
    fn generation_is_seeded() {
        let mut s = Scenario::default();
        let a = InitialConditions::generate(&s);
        assert_eq!(a, InitialConditions::generate(&s));
        assert_eq!(a.mrvs.len(), 40);
        s.seed = 2;
        assert_ne!(a, InitialConditions::generate(&s));
        let spread = (a.mrvs.iter().map(|m| m.pose.x * m.pose.x).sum::<f64>() / 40.0).sqrt();
        assert!(spread > 50.0 && spread < 200.0, "σ ≈ 100, got {spread}");
    }
}

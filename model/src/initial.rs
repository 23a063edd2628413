//! Initial conditions: true starting states and each filter's initial estimate and covariance,
//! drawn from the scenario and its seed, or read from a CSV file (the role of the report's
//! `data` input file).

use std::f64::consts::PI;

use crate::failures::Failures;
use crate::rng::{Stream, gaussian, stream_rng, uniform};
use crate::scenario::{BeaconLie, InitialEstimate, MrvSpec, Scenario};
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
    /// How its beacon lies, if it is one of the run's byzantine agents (`faults.byzantine_count`).
    pub lie: Option<BeaconLie>,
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
                MrvStart { pose, parked, estimate, covariance: e.p0, lie: None }
            })
            .collect::<Vec<_>>();
        let mut mrvs = mrvs;
        if s.faults.byzantine_count > 0 {
            let agents: Vec<u32> = (0..mrvs.len() as u32).filter(|&i| !mrvs[i as usize].parked).collect();
            for id in Failures::draw(s, &agents).liars {
                mrvs[id as usize].lie = Some(s.faults.byzantine_lie);
            }
        }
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

/// The columns of an initial-state file, in the order a file without header gives them.
pub const INITIAL_COLUMNS: [&str; 5] = ["id", "x", "y", "theta", "parked"];

/// Parses an initial-state CSV file: rows `id,x,y,theta[,parked]`, or any order of those
/// columns under a header that names them (`parked` optional). Fields may be quoted; blank
/// lines and `#` comments are skipped. Ids must be `0..n` with each exactly once; `parked` is
/// `0`/`1`/`true`/`false`. Errors name the line and the column.
pub fn parse_initial_csv(text: &str, origin: &str) -> Result<Vec<InitialRow>, InitialError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    // `columns[k]`: which of INITIAL_COLUMNS field k holds.
    let mut columns: Option<Vec<usize>> = None;
    let mut rows = Vec::new();
    // csv counts only the lines it returns records for; a line number in a message must be the
    // file's (comments and blank lines included), so it is counted from the byte offset.
    let mut lines = LineCounter::new(text);
    for record in reader.records() {
        let record = record.map_err(|e| InitialError::Line {
            origin: origin.to_string(),
            line: e.position().map_or(0, |p| lines.at(p.byte())),
            message: format!("not CSV: {e}"),
        })?;
        let line = record.position().map_or(0, |p| lines.at(p.byte()));
        let err = |message: String| InitialError::Line { origin: origin.to_string(), line, message };
        if record.iter().all(str::is_empty) {
            continue;
        }
        // A header names columns; a data row holds numbers, which name none.
        let names_a_column = record.iter().any(|f| INITIAL_COLUMNS.iter().any(|c| c.eq_ignore_ascii_case(f)));
        if columns.is_none() && rows.is_empty() && names_a_column {
            columns = Some(header_columns(&record).map_err(err)?);
            continue;
        }
        const IN_ORDER: [usize; 5] = [0, 1, 2, 3, 4];
        let map: &[usize] = match &columns {
            Some(m) => m,
            None => {
                if !(4..=5).contains(&record.len()) {
                    return Err(err(format!("expected 4 or 5 fields id,x,y,theta[,parked], found {}", record.len())));
                }
                &IN_ORDER[..record.len()]
            }
        };
        if record.len() != map.len() {
            return Err(err(format!("expected {} fields as the header says, found {}", map.len(), record.len())));
        }
        let mut field: [Option<&str>; 5] = [None; 5];
        for (k, &c) in map.iter().enumerate() {
            field[c] = record.get(k);
        }
        let get = |c: usize| field[c].unwrap_or("");
        let id: usize = get(0).parse().map_err(|_| err(format!("id `{}`: expected an integer ≥ 0", get(0))))?;
        let num = |c: usize| -> Result<f64, InitialError> {
            match get(c).parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(err(format!("{} `{}`: expected a finite number", INITIAL_COLUMNS[c], get(c)))),
            }
        };
        let parked = match field[4] {
            None | Some("0") | Some("false") | Some("") => false,
            Some("1") | Some("true") => true,
            Some(other) => return Err(err(format!("parked `{other}`: expected 0, 1, true or false"))),
        };
        rows.push(InitialRow { id, x: num(1)?, y: num(2)?, theta: num(3)?, parked });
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

/// Line numbers (1-based) of byte offsets visited in increasing order.
struct LineCounter<'a> {
    text: &'a [u8],
    byte: usize,
    line: usize,
}

impl<'a> LineCounter<'a> {
    fn new(text: &'a str) -> Self {
        Self { text: text.as_bytes(), byte: 0, line: 1 }
    }

    fn at(&mut self, byte: u64) -> usize {
        let to = (byte as usize).min(self.text.len());
        if to < self.byte {
            *self = Self { text: self.text, byte: 0, line: 1 };
        }
        self.line += self.text[self.byte..to].iter().filter(|&&b| b == b'\n').count();
        self.byte = to;
        self.line
    }
}

/// Which column each header field names; every column but `parked` must be there, once.
fn header_columns(header: &csv::StringRecord) -> Result<Vec<usize>, String> {
    let mut map = Vec::with_capacity(header.len());
    for (k, name) in header.iter().enumerate() {
        let Some(c) = INITIAL_COLUMNS.iter().position(|n| n.eq_ignore_ascii_case(name)) else {
            return Err(format!(
                "column {} `{name}`: not a column of an initial-state file ({})",
                k + 1,
                INITIAL_COLUMNS.join(", ")
            ));
        };
        if map.contains(&c) {
            return Err(format!("column {} `{name}`: named twice in the header", k + 1));
        }
        map.push(c);
    }
    if let Some(missing) = INITIAL_COLUMNS[..4].iter().enumerate().find(|(c, _)| !map.contains(c)) {
        return Err(format!("the header has no `{}` column (expected id, x, y, theta[, parked])", missing.1));
    }
    Ok(map)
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
    fn columns_are_read_by_header_name_and_fields_may_be_quoted() {
        let text = "# a comment\n\ntheta, ID ,parked,y,x\n\"0.5\",\"1\",true,3,\"2\"\n0,0,0,4,-1\n";
        let rows = parse_initial_csv(text, "s.csv").expect("valid");
        assert_eq!(rows[0], InitialRow { id: 0, x: -1.0, y: 4.0, theta: 0.0, parked: false });
        assert_eq!(rows[1], InitialRow { id: 1, x: 2.0, y: 3.0, theta: 0.5, parked: true });
        // Errors still name the line (comments and blank lines counted) and the column.
        let e = parse_initial_csv("# c\nid,theta,x,y\n0,0,1,\"2,5\"\n", "s.csv").unwrap_err();
        assert_eq!(e.to_string(), "s.csv: line 3: y `2,5`: expected a finite number");
        let e = parse_initial_csv("id,x,y,heading\n0,1,2,3\n", "s.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.csv: line 1: column 4 `heading`: not a column of an initial-state file (id, x, y, theta, parked)"
        );
        let e = parse_initial_csv("id,x,y\n0,1,2\n", "s.csv").unwrap_err();
        assert!(e.to_string().contains("no `theta` column"), "{e}");
        let e = parse_initial_csv("id,x,y,theta\n0,1,2\n", "s.csv").unwrap_err();
        assert_eq!(e.to_string(), "s.csv: line 2: expected 4 fields as the header says, found 3");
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

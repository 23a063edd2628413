//! `swarm view RUN_DIR`: writes `view.html`, one self-contained page (no network, no CDN) that
//! animates a run from its recording on a canvas.
//!
//! The frames are embedded as base64 little-endian `f32` (ten values per MRV and frame: true
//! x, y, θ; estimate x, y, θ; covariance xx, xy, yy; flags = mode + 16·beacon + 32·sees-target),
//! decimated in time so that a page never holds more than [`MAX_VALUES`] values. A Gaussian-sum
//! run (`estimator.kind = gsf`) adds its bearing hypotheses as `f32` quadruples (MRV, x, y,
//! weight) with each embedded frame's first index, drawn as weighted ghosts. A run with messages
//! (`comms`) adds, per embedded frame, its deliveries as sender–receiver pairs (drawn as links)
//! and each MRV's sent bytes in hex (shown for the MRV under the pointer).

use std::path::{Path, PathBuf};

use anyhow::Result;
use serde_json::json;

use base::errors::bad_input;
use recording::RecordingReader;

/// Largest number of embedded values (about 16 MB of f32, 21 MB of base64).
pub const MAX_VALUES: usize = 4_000_000;
const TEMPLATE: &str = include_str!("viewer.html");
const PER_MRV: usize = 10;

fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(T[(n >> 18) as usize & 63] as char);
        out.push(T[(n >> 12) as usize & 63] as char);
        out.push(if c.len() > 1 { T[(n >> 6) as usize & 63] as char } else { '=' });
        out.push(if c.len() > 2 { T[n as usize & 63] as char } else { '=' });
    }
    out
}

/// One run as the page's JSON.
fn run_json(name: &str, dir: &Path, budget: usize) -> Result<serde_json::Value> {
    let path = dir.join("run.bin");
    let mut r = RecordingReader::open(&path)?;
    let header = r.header.clone();
    let scenario = recording::recorded_scenario(&path, &header)?;
    let n = header.mrvs as usize;
    let total_frames = (header.ticks / u64::from(header.every.max(1)) + 2) as usize;
    let stride = (total_frames * n * PER_MRV).div_ceil(budget.max(1)).max(1);
    let mut times = Vec::new();
    let mut data: Vec<u8> = Vec::new();
    let mut hyp = Hypotheses::default();
    let mut msg = Messages::default();
    let mut own = Values::new(&r.declarations, n);
    let mut k = 0usize;
    let mut last: Option<recording::Frame> = None;
    while let Some(f) = r.next_frame()? {
        if k.is_multiple_of(64) && base::signals::abandon_writing() {
            return Err(recording::RecordingError::Interrupted { path }.into());
        }
        if k.is_multiple_of(stride) {
            push_frame(&mut times, &mut data, &mut hyp, &f);
            msg.push(&f);
            own.push(&f);
            last = None;
        } else {
            last = Some(f);
        }
        k += 1;
    }
    // Always show the final state.
    if let Some(f) = last {
        push_frame(&mut times, &mut data, &mut hyp, &f);
        msg.push(&f);
        own.push(&f);
    }
    hyp.start.push(hyp.count);
    Ok(json!({
        "name": name,
        "n": n,
        "dt": header.dt,
        "times": times,
        "parked": header.parked,
        // `faults.byzantine_count`: the MRVs whose beacon the world relayed as a lie.
        "liars": model::InitialConditions::generate(&scenario)
            .mrvs
            .iter()
            .enumerate()
            .filter(|(_, m)| m.lie.is_some())
            .map(|(i, _)| i)
            .collect::<Vec<_>>(),
        "truncated": r.truncated,
        "measurement": format!("{:?}", scenario.measurement).to_lowercase(),
        "rb": scenario.vehicle.body_radius,
        "target_range": scenario.sensing.target_range,
        "mrv_range": scenario.sensing.mrv_range,
        "arrival": scenario.arrival.radius,
        "safety": format!("{:?}", scenario.control.safety).to_lowercase(),
        // The centre distance the safety filter keeps (2·r_b + margin).
        "keep": 2.0 * scenario.vehicle.body_radius + scenario.control.safety_margin,
        "frames": base64(&data),
        "hyp": base64(&hyp.data),
        "hyp_start": hyp.start,
        "messages": scenario.messages_on(),
        "msg_links": msg.links,
        "msg_sent": msg.sent,
        // The agents' own values: names, units, and per frame and MRV every column (NaN: none).
        "values": own.json(),
    }))
}

/// The values the agents declared of their own, frame by frame, for the chart under the scene:
/// `f32` per embedded frame, MRV and value column (the union of every MRV's names).
struct Values {
    columns: Vec<ipc::Channel>,
    /// Per MRV, the column of each of its values.
    at: Vec<Vec<usize>>,
    n: usize,
    data: Vec<u8>,
}

impl Values {
    fn new(d: &recording::RunDeclarations, n: usize) -> Self {
        Self { columns: d.columns(), at: d.column_of_each(), n, data: Vec::new() }
    }

    fn push(&mut self, f: &recording::Frame) {
        if self.columns.is_empty() {
            return;
        }
        let w = self.columns.len();
        let mut row = vec![f32::NAN; self.n * w];
        for t in f.telemetry.iter().flat_map(|t| &t.rows) {
            let i = t.mrv as usize;
            for (k, v) in t.values.iter().enumerate() {
                if let (Some(&col), true) = (self.at.get(i).and_then(|a| a.get(k)), i < self.n) {
                    row[i * w + col] = *v as f32;
                }
            }
        }
        self.data.extend(row.iter().flat_map(|v| v.to_le_bytes()));
    }

    fn json(&self) -> serde_json::Value {
        if self.columns.is_empty() {
            return serde_json::Value::Null;
        }
        json!({
            "names": self.columns.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
            "units": self.columns.iter().map(|c| c.unit.as_str()).collect::<Vec<_>>(),
            "data": base64(&self.data),
        })
    }
}

/// The embedded messages: per frame, its deliveries as flat `[from, to, …]` and each sender's
/// bytes in hex.
#[derive(Default)]
struct Messages {
    links: Vec<Vec<u32>>,
    sent: Vec<std::collections::BTreeMap<u32, String>>,
}

impl Messages {
    fn push(&mut self, f: &recording::Frame) {
        let Some(m) = &f.messages else { return };
        self.links.push(m.delivered.iter().flat_map(|d| [d.from, d.to]).collect());
        self.sent.push(m.sent.iter().map(|s| (s.mrv, s.bytes.iter().map(|b| format!("{b:02x}")).collect())).collect());
    }
}

/// The embedded hypotheses: `f32` quadruples and the first of each frame's.
#[derive(Default)]
struct Hypotheses {
    data: Vec<u8>,
    start: Vec<usize>,
    count: usize,
}

fn push_frame(times: &mut Vec<f64>, data: &mut Vec<u8>, hyp: &mut Hypotheses, f: &recording::Frame) {
    times.push(f.time);
    hyp.start.push(hyp.count);
    for h in &f.hypotheses {
        for v in [h.mrv as f32, h.x, h.y, h.weight] {
            hyp.data.extend_from_slice(&v.to_le_bytes());
        }
        hyp.count += 1;
    }
    for m in &f.mrvs {
        let flags = f32::from(m.mode) + 16.0 * f32::from(m.beacon.min(1)) + 32.0 * f32::from(m.sees_target.min(1));
        let vals = [
            m.truth[0] as f32,
            m.truth[1] as f32,
            m.truth[2] as f32,
            m.estimate[0] as f32,
            m.estimate[1] as f32,
            m.estimate[2] as f32,
            m.covariance[0],
            m.covariance[1],
            m.covariance[3],
            flags,
        ];
        for v in vals {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// `s` as HTML text: the five characters that could end it or open markup, escaped.
fn html_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// The template with each placeholder replaced in one pass, so that a value that happens to
/// contain another placeholder's name is left as it is.
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + values.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = template;
    while let Some((at, key, value)) =
        values.iter().filter_map(|(k, v)| rest.find(k).map(|i| (i, *k, *v))).min_by_key(|(i, _, _)| *i)
    {
        out.push_str(&rest[..at]);
        out.push_str(value);
        rest = &rest[at + key.len()..];
    }
    out.push_str(rest);
    out
}

/// Writes `view.html` into `dir` (a run folder, or a folder of variants) and returns its path.
pub fn write_view(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: not a run folder", dir.display())));
    }
    let runs: Vec<(String, PathBuf)> = if dir.join("run.bin").is_file() {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
        vec![(name, dir.to_path_buf())]
    } else {
        crate::variant_dirs(dir)
    };
    if runs.is_empty() {
        return Err(bad_input(format!("{}: no run.bin here or in a sub-folder", dir.display())));
    }
    let budget = MAX_VALUES / runs.len();
    let data: Vec<serde_json::Value> = runs.iter().map(|(n, d)| run_json(n, d, budget)).collect::<Result<_>>()?;
    let title = dir
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "run".into());
    // Folder names reach the page: as text in `<title>`, and inside the JSON of a `<script>`,
    // where no `<` may open a tag or a comment (`\u003c` is the same character to JSON).
    let payload = serde_json::to_string(&data)?.replace('<', "\\u003c");
    // The modes' legend names and colours: the one mode table of every output, and the agents'
    // own declared modes (by value; a value two agents named differently shows both names).
    let styles = &recording::modes::MODE_STYLES;
    let mut labels: Vec<String> = styles.iter().map(|s| s.label.to_string()).collect();
    let mut own: Vec<Vec<String>> = vec![Vec::new(); ipc::MAX_DECLARED_MODES];
    for (_, d) in &runs {
        let r = RecordingReader::open(&d.join("run.bin"))?;
        for decl in r.declarations.mrvs.iter().flatten() {
            for (k, m) in decl.modes.iter().enumerate() {
                if !own[k].contains(m) {
                    own[k].push(m.clone());
                }
            }
        }
    }
    labels.extend(own.iter().enumerate().map(|(k, names)| {
        if names.is_empty() { format!("mode {}", usize::from(ipc::FIRST_DECLARED_MODE) + k) } else { names.join(" / ") }
    }));
    let modes = serde_json::to_string(&labels)?;
    let colours =
        serde_json::to_string(&(0..labels.len()).map(|m| recording::modes::mode_hex(m as u8)).collect::<Vec<_>>())?;
    let html = fill(
        TEMPLATE,
        &[("__TITLE__", &html_text(&title)), ("__MODES__", &modes), ("__COLORS__", &colours), ("__DATA__", &payload)],
    );
    let out = dir.join("view.html");
    crate::files::write_whole(&out, html.as_bytes())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_the_standard() {
        assert_eq!(super::base64(b""), "");
        assert_eq!(super::base64(b"f"), "Zg==");
        assert_eq!(super::base64(b"fo"), "Zm8=");
        assert_eq!(super::base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn folder_names_cannot_inject_markup() {
        assert_eq!(super::html_text("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&#39;");
        let page = super::fill(
            "<title>__TITLE__</title><script>__DATA__</script>",
            &[
                ("__TITLE__", &super::html_text("</title><script>alert(1)</script> __DATA__")),
                ("__DATA__", "[\"__TITLE__\"]"),
            ],
        );
        assert_eq!(
            page,
            "<title>&lt;/title&gt;&lt;script&gt;alert(1)&lt;/script&gt; __DATA__</title><script>[\"__TITLE__\"]</script>"
        );
    }
}

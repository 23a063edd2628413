//! PNG figures in the style of the report, always drawn from recordings (`run.bin`), so that
//! `swarm plot` redraws exactly what `swarm sim` and `swarm run` drew.
//!
//! - Fig. 2: full-state estimation errors with the fix noise behind them (`estimation.rs`).
//! - Fig. 3: range, relative-heading and heading errors with the range noise (`estimation.rs`).
//! - Fig. 4: the states during the Fig. 3 manoeuvre (`estimation.rs`).
//! - Fig. 8: one MRV's path past a parked MRV with and without repulsion (`paths.rs`).
//! - Fig. 10: the swarm's paths, split by who arrived only with cooperation (`paths.rs`).
//! - Fig. 11: final positions around the target (`paths.rs`).
//! - Beyond the report: search paths (`paths.rs`), the closest pair of bodies over time
//!   (`separation.rs`), and a Gaussian-sum estimator's mirror share and hypotheses
//!   (`hypotheses.rs`).
//!
//! And the charts of Monte Carlo and latency profiles (`charts.rs`).

pub mod charts;
mod estimation;
pub mod hypotheses;
mod paths;
pub mod separation;
pub mod values;

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::{BitMapBackend, DrawingArea, IntoDrawingArea, WHITE};

use model::Scenario;
use model::scenario::{ControlLaw, Measurement};

use recording::{Frame, Header, RecordingReader};

static FONT: Once = Once::new();

/// Registers the embedded font (DejaVu Sans, Bitstream Vera licence) once.
fn ensure_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes);
    });
}

/// A recording loaded whole.
pub struct Loaded {
    pub header: Header,
    pub scenario: Scenario,
    pub frames: Vec<Frame>,
    /// What the agents declared of their own (format 4; empty before).
    pub declarations: recording::RunDeclarations,
}

pub fn load(dir: &Path) -> Result<Loaded> {
    let mut r = RecordingReader::open(&dir.join("run.bin"))?;
    let scenario = recorded_scenario(dir, &r)?;
    let frames = r.read_all(base::signals::abandon_writing)?;
    if frames.is_empty() {
        let len = std::fs::metadata(dir.join("run.bin")).map_or(0, |m| m.len());
        return Err(recording::RecordingError::Empty { path: dir.join("run.bin"), len }.into());
    }
    Ok(Loaded { header: r.header.clone(), scenario, frames, declarations: r.declarations.clone() })
}

fn recorded_scenario(dir: &Path, r: &RecordingReader) -> Result<Scenario> {
    Ok(recording::recorded_scenario(&dir.join("run.bin"), &r.header)?)
}

/// The figures a recorded run asks for, from its header alone (no frames are read).
fn wanted_in(dir: &Path) -> Result<Vec<String>> {
    let r = RecordingReader::open(&dir.join("run.bin"))?;
    Ok(wanted(&recorded_scenario(dir, &r)?))
}

/// The figures a scenario asks for (resolving `auto`).
pub fn wanted(s: &Scenario) -> Vec<String> {
    let mut out = Vec::new();
    for f in &s.output.figures {
        if f == "auto" {
            match (s.control.law, s.measurement) {
                (ControlLaw::Prescribed, Measurement::Full) => out.push("fig2".into()),
                (ControlLaw::Prescribed, Measurement::Partial) => out.extend(["fig3".into(), "fig4".into()]),
                (ControlLaw::Prescribed, Measurement::Truth) => out.push("fig4".into()),
                (ControlLaw::Gradient, _) => out.extend(["fig10".into(), "fig11".into()]),
            }
        } else {
            out.push(f.clone());
        }
    }
    // A search is always shown (the built-in scenarios name their figures, not `auto`).
    let searching = s.control.law == ControlLaw::Gradient && s.control.search != model::scenario::SearchPattern::None;
    if searching && !out.is_empty() && !out.iter().any(|f| f == "search") {
        out.push("search".into());
    }
    // So is a change to how bodies keep apart.
    let guarded = s.control.law == ControlLaw::Gradient
        && (s.control.safety != model::scenario::Safety::None
            || s.control.repulsion_model != model::scenario::RepulsionModel::Report);
    if guarded && !out.is_empty() && !out.iter().any(|f| f == "separation") {
        out.push("separation".into());
    }
    // And a Gaussian sum's hypotheses.
    let summing = s.estimator.kind == model::scenario::EstimatorKind::Gsf && s.measurement != Measurement::Truth;
    if summing && !out.is_empty() && !out.iter().any(|f| f == "hypotheses") {
        out.push("hypotheses".into());
    }
    out.dedup();
    out
}

/// Figures that compare variants, drawn in the top folder.
const COMPARISON: [&str; 3] = ["fig8", "fig10", "fig11"];

/// Draws the single-run figures of one run folder.
pub fn draw_run(dir: &Path, with_swarm_figures: bool) -> Result<Vec<PathBuf>> {
    ensure_font();
    if !dir.join("run.bin").exists() {
        return Ok(Vec::new()); // output.recording = false
    }
    let names = wanted_in(dir)?;
    let own = |n: &String| {
        matches!(n.as_str(), "fig2" | "fig3" | "fig4" | "search" | "separation" | "hypotheses")
            || (with_swarm_figures && COMPARISON.contains(&n.as_str()))
    };
    if !names.iter().any(own) {
        return Ok(Vec::new());
    }
    let run = load(dir)?;
    let mut out = Vec::new();
    for name in wanted(&run.scenario) {
        let path = dir.join(format!("{name}.png"));
        let drawn = whole_or_none(&path, |tmp| match name.as_str() {
            "fig2" => estimation::fig2(&run, tmp).map(|_| true),
            "fig3" => estimation::fig3(&run, tmp).map(|_| true),
            "fig4" => estimation::fig4(&run, tmp).map(|_| true),
            "search" => paths::search(&run, tmp).map(|_| true),
            "separation" => separation::separation(&run, tmp).map(|_| true),
            "hypotheses" => hypotheses::hypotheses(&run, tmp).map(|_| true),
            n if with_swarm_figures && COMPARISON.contains(&n) => paths::draw(n, &run, None, tmp).map(|_| true),
            _ => Ok(false),
        })?;
        if drawn {
            out.push(path);
        }
    }
    Ok(out)
}

/// Draws `value_<name>.png` into `dir` (`swarm plot --value NAME`): one of the values the agents
/// declared of their own, every MRV that declares it over time.
pub fn draw_value(dir: &Path, name: &str) -> Result<PathBuf> {
    ensure_font();
    let run = load(dir)?;
    let columns = run.declarations.columns();
    if !columns.iter().any(|c| c.name == name) {
        let declared: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
        return Err(base::errors::bad_input(format!(
            "--value {name}: no agent of {} declared a value `{name}` (declared: {})",
            dir.display(),
            if declared.is_empty() { "none".to_string() } else { declared.join(", ") }
        )));
    }
    let path = dir.join(format!("value_{name}.png"));
    whole_or_none(&path, |tmp| values::value(&run, name, tmp).map(|_| true))?;
    Ok(path)
}

/// Draws the comparison figures of a scenario with variants into `dir`, from the first two
/// variant folders (`with`, then `without`).
pub fn draw_comparison(dir: &Path, variants: &[(String, PathBuf)]) -> Result<Vec<PathBuf>> {
    ensure_font();
    let Some((_, first)) = variants.first() else { return Ok(Vec::new()) };
    if variants.iter().any(|(_, d)| !d.join("run.bin").exists()) {
        return Ok(Vec::new()); // output.recording = false
    }
    if !wanted_in(first)?.iter().any(|n| COMPARISON.contains(&n.as_str())) {
        return Ok(Vec::new());
    }
    let with = load(first)?;
    let without = match variants.get(1) {
        Some((_, p)) => Some(load(p)?),
        None => None,
    };
    let mut out = Vec::new();
    for name in wanted(&with.scenario) {
        if !COMPARISON.contains(&name.as_str()) {
            continue;
        }
        let path = dir.join(format!("{name}.png"));
        whole_or_none(&path, |tmp| paths::draw(&name, &with, without.as_ref(), tmp).map(|_| true))?;
        out.push(path);
    }
    Ok(out)
}

/// Draws into a temporary name beside `path` and renames it into place when whole, so that a
/// full disk or a read-only folder never leaves a 0-byte or half figure under its real name.
/// The error names the figure and the cause once.
fn whole_or_none(path: &Path, draw: impl FnOnce(&Path) -> Result<bool>) -> Result<bool> {
    let staged = crate::files::Staged::new(path)?;
    let drawn = draw(staged.tmp()).map_err(|e| anyhow::anyhow!("drawing {}: {}", path.display(), one_cause(&e)))?;
    if base::signals::abandon_writing() {
        return Err(base::errors::Interrupted::at(format!("drawing {} (not written)", path.display())));
    }
    if drawn {
        staged.commit()?;
    }
    Ok(drawn)
}

/// The innermost cause of an error, once (a chain that repeats its cause prints it once).
fn one_cause(e: &anyhow::Error) -> String {
    let mut seen: Vec<String> = Vec::new();
    for c in e.chain() {
        let t = plain(&c.to_string());
        if !seen.iter().any(|s| s.contains(&t) || t.contains(s.as_str())) {
            seen.push(t);
        }
    }
    seen.join(": ")
}

/// plotters reports an I/O failure in debug form (`ImageError(IoError(Custom { … error: "No
/// space left on device (os error 28)" }))`): the quoted cause, or the words before the debug.
fn plain(text: &str) -> String {
    if let Some(i) = text.find("error: \"") {
        let rest = &text[i + 8..];
        if let Some(j) = rest.find('"') {
            return rest[..j].to_string();
        }
    }
    if text.contains('{') || text.contains("Error(") {
        return text.split(['(', '{']).next().unwrap_or(text).trim().trim_end_matches(':').to_string();
    }
    text.to_string()
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Draws a figure of `size` pixels on a white canvas (`draw` gets its drawing area) and writes
/// it to `path` as a PNG with the `png` crate, in the encoding plotters' `image` back end used
/// (8-bit RGB, fast deflate, adaptive filters): the same bytes without `image` and its JPEG, BMP
/// and GIF codecs in the build (docs/development.md, the build).
pub(crate) fn draw_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult,
) -> DrawResult {
    ensure_font();
    let mut rgb = vec![0; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(root)?;
    }
    write_png(path, size, &rgb)
}

/// The pixels of [`draw_png`] as a PNG file (one copy of the encoder, whatever the figure).
fn write_png(path: &Path, size: (u32, u32), rgb: &[u8]) -> DrawResult {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut encoder = png::Encoder::new(&mut file, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    std::io::Write::flush(&mut file)?;
    Ok(())
}

fn boxed(e: Box<dyn std::error::Error>) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

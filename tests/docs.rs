//! The guide holds together: every relative link and anchor of every page resolves, the README
//! stays short, and every command block of `docs/getting-started.md` runs.

use std::path::{Path, PathBuf};

use crate::util::{RunGuard, swarm_exe, tmp};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every Markdown file of the repository a reader meets (not `target/`, not hidden folders).
fn pages() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![repo()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !name.starts_with('.') && name != "target" && name != "node_modules" {
                    stack.push(p);
                }
            } else if name.ends_with(".md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// GitHub's anchor of a heading: lower case, punctuation but `-` and `_` dropped, spaces → `-`.
fn slug(heading: &str) -> String {
    heading
        .trim_start_matches('#')
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// Lines outside fenced code blocks, with their numbers.
fn prose(text: &str) -> Vec<(usize, &str)> {
    let mut fence = false;
    let mut out = Vec::new();
    for (n, l) in text.lines().enumerate() {
        if l.starts_with("```") {
            fence = !fence;
            continue;
        }
        if !fence {
            out.push((n + 1, l));
        }
    }
    out
}

fn anchors(text: &str) -> Vec<String> {
    let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut out = Vec::new();
    for (_, l) in prose(text) {
        if l.starts_with('#') && l.trim_start_matches('#').starts_with(' ') {
            let s = slug(l);
            let n = seen.entry(s.clone()).or_insert(0);
            out.push(if *n == 0 { s.clone() } else { format!("{s}-{n}") });
            *n += 1;
        }
    }
    out
}

/// `](target)` of every inline link and image.
fn links(line: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(j) = after.find(')') else { break };
        out.push(&after[..j]);
        rest = &after[j..];
    }
    out
}

#[test]
fn every_relative_link_and_anchor_resolves() {
    let mut bad = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for (n, line) in prose(&text) {
            for t in links(line) {
                if t.contains("://") || t.starts_with("mailto:") || t.contains(' ') {
                    continue;
                }
                checked += 1;
                let (path, anchor) = t.split_once('#').unwrap_or((t, ""));
                let target = if path.is_empty() { page.clone() } else { page.parent().unwrap().join(path) };
                let shown = format!("{}:{n}: {t}", page.strip_prefix(repo()).unwrap_or(&page).display());
                if !target.exists() {
                    bad.push(format!("{shown}: no such file"));
                    continue;
                }
                if !anchor.is_empty() && target.extension().is_some_and(|e| e == "md") {
                    let theirs = anchors(&std::fs::read_to_string(&target).unwrap());
                    if !theirs.iter().any(|a| a == anchor) {
                        bad.push(format!("{shown}: no heading with this anchor"));
                    }
                }
            }
        }
    }
    assert!(checked > 100, "only {checked} links found: is the parser broken?");
    assert!(bad.is_empty(), "{} broken links:\n{}", bad.len(), bad.join("\n"));
}

/// Every page of the guide is one page: no heading twice, nothing after its closing links, and
/// every protocol version a page names is `ipc::PROTOCOL_VERSION`.
#[test]
fn pages_repeat_no_heading_end_at_their_links_and_name_the_current_protocol() {
    let version = ipc::PROTOCOL_VERSION.to_string();
    let mut bad = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let shown = page.strip_prefix(repo()).unwrap_or(&page).display().to_string();
        let lines = prose(&text);
        let headings: Vec<(usize, String)> =
            lines.iter().filter(|(_, l)| l.starts_with('#')).map(|(n, l)| (*n, slug(l))).collect();
        for (i, (n, h)) in headings.iter().enumerate() {
            if headings[..i].iter().any(|(_, o)| o == h) {
                bad.push(format!("{shown}:{n}: heading `{h}` again"));
            }
        }
        // A guide page ends with `---` and its ← … → links; nothing may follow them.
        if let Some(rule) = lines.iter().rposition(|(_, l)| *l == "---")
            && lines[rule..].iter().any(|(_, l)| l.starts_with('←'))
            && let Some((n, _)) = lines[rule..].iter().find(|(_, l)| l.starts_with('#'))
        {
            bad.push(format!("{shown}:{n}: a section after the page's closing links"));
        }
        for (n, l) in &lines {
            for needle in ["protocol version, ", "Protocol version ", "protocol version ", "(version "] {
                for (at, _) in l.match_indices(needle) {
                    let after = &l[at + needle.len()..];
                    let number: String = after.chars().take_while(char::is_ascii_digit).collect();
                    // "Version 5 (against 4)" and "since protocol version 2" name old versions on
                    // purpose.
                    let since = l[..at].ends_with("since ");
                    if !number.is_empty()
                        && number != version
                        && !since
                        && !after[number.len()..].starts_with(" (against")
                    {
                        bad.push(format!("{shown}:{n}: names protocol version {number}, the protocol is {version}"));
                    }
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_readme_is_short_and_starts_with_the_two_commands() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let lines = readme.lines().count();
    assert!(lines <= 250, "README.md has {lines} lines; the rest belongs in docs/");
    let first_block = readme.split("```sh\n").nth(1).and_then(|b| b.split("```").next()).expect("a command block");
    assert!(first_block.contains("swarm run"), "the main job first: {first_block}");
    assert!(
        first_block.contains("cargo test --profile test-opt --workspace --all-features"),
        "the tests: {first_block}"
    );
}

/// Each command of the ```sh blocks of `docs/getting-started.md`, run as a user would in a
/// fresh folder (`target/release/swarm` is the binary under test; `cargo build` is done; a
/// `swarm run` gets the test's own run id).
#[test]
fn every_command_block_of_getting_started_runs() {
    let text = std::fs::read_to_string(repo().join("docs/getting-started.md")).unwrap();
    let d = tmp();
    let mut ran = 0;
    for block in text.split("```sh\n").skip(1) {
        let block = block.split("```").next().unwrap();
        for line in block.lines() {
            let cmd = line.split(" #").next().unwrap().trim();
            if cmd.is_empty() || cmd.starts_with('#') || cmd.starts_with("cargo build") {
                continue;
            }
            let g = RunGuard::new();
            let exe = swarm_exe().display().to_string();
            let mut cmd = cmd.replace("target/release/swarm", &exe);
            if let Some(rest) = cmd.strip_prefix(&format!("{exe} run")) {
                cmd = format!("{exe} run --run {}{rest}", g.id);
            }
            let o = std::process::Command::new("sh").args(["-c", &cmd]).current_dir(d.path()).output().expect("sh");
            assert!(
                o.status.success(),
                "docs/getting-started.md: `{line}` failed ({:?}):\n{}",
                o.status,
                String::from_utf8_lossy(&o.stderr)
            );
            g.assert_clean();
            ran += 1;
        }
    }
    assert!(ran >= 5, "only {ran} commands in getting-started's blocks");
    let _ = Path::new("");
}

/// The crates in the order the README's architecture draws them: each may depend only on
/// crates before it (the `ros2` wire crate stands apart, below `remote` and `live`).
const LAYERS: [&str; 16] = [
    "model",
    "ros2",
    "ipc",
    "base",
    "agents",
    "world",
    "native",
    "runtime",
    "remote",
    "recording",
    "outputs",
    "live",
    "runner",
    "mc",
    "bench",
    "mrv-swarm",
];

/// The workspace crates a manifest's `[dependencies]` name (dev-dependencies may reach anywhere).
fn workspace_deps(manifest: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(manifest).unwrap_or_else(|e| panic!("{}: {e}", manifest.display()));
    let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", manifest.display()));
    let deps = table.get("dependencies").and_then(|d| d.as_table()).cloned().unwrap_or_default();
    deps.keys().filter(|k| LAYERS.contains(&k.as_str())).cloned().collect()
}

#[test]
fn no_crate_depends_on_one_above_it() {
    let root: toml::Table = toml::from_str(&std::fs::read_to_string(repo().join("Cargo.toml")).unwrap()).unwrap();
    let members: Vec<String> = root["workspace"]["members"]
        .as_array()
        .expect("members")
        .iter()
        .map(|m| m.as_str().expect("a member path").to_string())
        .collect();
    let mut crates: Vec<(String, PathBuf)> =
        members.iter().map(|m| (m.clone(), repo().join(m).join("Cargo.toml"))).collect();
    crates.push(("mrv-swarm".into(), repo().join("Cargo.toml")));
    let rank = |name: &str| LAYERS.iter().position(|l| *l == name);
    let mut wrong = Vec::new();
    for (name, manifest) in &crates {
        let me = rank(name).unwrap_or_else(|| panic!("crate `{name}` is not in LAYERS (tests/docs.rs) nor the README"));
        for dep in workspace_deps(manifest) {
            if rank(&dep).expect("a layer") >= me {
                wrong.push(format!("{name} → {dep}"));
            }
        }
    }
    assert!(wrong.is_empty(), "dependencies that run back up the layers: {wrong:?}");
}

/// Every source path the README and docs/ name in backticks (`crate/src/….rs`, `src/…`) exists.
#[test]
fn every_source_file_the_docs_name_exists() {
    let mut missing = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for (i, chunk) in text.split('`').enumerate() {
            // Odd chunks are inside backticks.
            if i % 2 == 0 || chunk.contains(' ') || !(chunk.ends_with(".rs") || chunk.ends_with('/')) {
                continue;
            }
            let first = chunk.split('/').next().unwrap_or_default();
            let rooted = first == "src" || LAYERS.contains(&first) || first == "tests" || first == "examples";
            if rooted && chunk.contains('/') && !repo().join(chunk).exists() {
                missing.push(format!("{}: `{chunk}`", page.strip_prefix(repo()).unwrap_or(&page).display()));
            }
        }
    }
    assert!(missing.is_empty(), "the docs name files that do not exist: {missing:#?}");
}

/// docs/performance.md's tables are one `swarm bench --markdown` run: between its markers, the
/// bench's heading, the machine, and tables whose every row has its header's columns.
#[test]
fn the_performance_page_holds_one_bench_run_between_its_markers() {
    let page = std::fs::read_to_string(repo().join("docs/performance.md")).unwrap();
    let tables = bench::between_markers(&page).expect("docs/performance.md has the `swarm bench` markers");
    assert!(tables.starts_with("### `swarm bench"), "the run's heading first: {}", &tables[..tables.len().min(200)]);
    assert!(tables.contains("\nMachine: "), "the machine it ran on");
    let mut count = 0;
    let lines: Vec<&str> = tables.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        if !(lines[i].starts_with('|')
            && lines.get(i + 1).is_some_and(|l| l.starts_with("|---") || l.starts_with("|:")))
        {
            i += 1;
            continue;
        }
        let cols = |l: &str| l.trim().trim_matches('|').split('|').count();
        let want = cols(lines[i]);
        assert_eq!(cols(lines[i + 1]), want, "rule of the table `{}`", lines[i]);
        let mut j = i + 2;
        while j < lines.len() && lines[j].starts_with('|') {
            assert_eq!(cols(lines[j]), want, "row `{}` of the table `{}`", lines[j], lines[i]);
            j += 1;
        }
        assert!(j > i + 2, "the table `{}` has no rows", lines[i]);
        count += 1;
        i = j;
    }
    assert!(count >= 10, "{count} tables between the markers: the whole run, not a part");
    // Every section's table: a page made from `--only` or `--quick` is not the product's.
    for heading in [
        "| in-process engine |",
        "| latency and loss,",
        "| lockstep, N agent processes,",
        "| lockstep ticks/s, N agent processes,",
        "through Zenoh bridges",
        "| round trip world → agent → world, N = 1 |",
        "| round trip, N = 1,",
        "| real time, N = 40, speed-up |",
        "| start-up, N agent processes |",
        "| agent ceiling |",
        "| Foxglove,",
        "| `--ros2`, a subscriber to every topic,",
    ] {
        assert!(tables.contains(heading), "docs/performance.md: no `{heading}` table between the markers");
    }
    assert!(!tables.contains("--quick"), "docs/performance.md holds a `--quick` run");
    assert_eq!(page.matches(bench::BEGIN).count(), 1, "one run, once");
}

/// Issue 53: every size a page gives a message type is that type's size in `ipc` (`the
/// 2,208-byte `SensorSample``, `` `Command` (568 bytes)``, `the sample is 2208 bytes`, an
/// anchor `#sensorsample-2208-bytes…`); "grew from A to B" names an old size on purpose.
#[test]
fn every_message_size_a_page_names_is_the_size_of_its_type() {
    let sizes: Vec<(&str, usize)> = ipc::layout::structs().iter().map(|s| (s.name, s.size)).collect();
    let size_of = |name: &str| sizes.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(_, s)| *s);
    let number = |s: &str| s.replace(',', "").parse::<usize>().ok();
    let mut bad = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let shown = page.strip_prefix(repo()).unwrap_or(&page).display().to_string();
        for (n, line) in text.lines().enumerate() {
            let words: Vec<&str> = line.split_whitespace().collect();
            for (i, w) in words.iter().enumerate() {
                let ty = |w: &str| {
                    let t = w.trim_matches(|c: char| !c.is_alphanumeric() && c != '`');
                    t.strip_prefix('`')
                        .and_then(|t| t.strip_suffix('`'))
                        .filter(|t| size_of(t).is_some())
                        .map(str::to_string)
                };
                // `2,208-byte `SensorSample``
                if let Some(num) = w.strip_suffix("-byte").and_then(number)
                    && let Some(t) = words.get(i + 1).and_then(|w| ty(w))
                {
                    checked += 1;
                    if size_of(&t) != Some(num) {
                        bad.push(format!("{shown}:{}: {num}-byte `{t}`: it is {:?} bytes", n + 1, size_of(&t)));
                    }
                }
                // `` `Command` (568 bytes) ``
                if let Some(t) = ty(w)
                    && let Some(num) = words.get(i + 1).and_then(|w| w.strip_prefix('(')).and_then(number)
                    && words.get(i + 2).is_some_and(|w| w.starts_with("bytes"))
                {
                    checked += 1;
                    if size_of(&t) != Some(num) {
                        bad.push(format!("{shown}:{}: `{t}` ({num} bytes): it is {:?} bytes", n + 1, size_of(&t)));
                    }
                }
                // "The sample is 2208 bytes"
                if *w == "sample"
                    && words.get(i + 1) == Some(&"is")
                    && let Some(num) = words.get(i + 2).and_then(|w| number(w))
                    && words.get(i + 3).is_some_and(|w| w.starts_with("bytes"))
                {
                    checked += 1;
                    if size_of("SensorSample") != Some(num) {
                        bad.push(format!(
                            "{shown}:{}: the sample is {num} bytes: it is {:?}",
                            n + 1,
                            size_of("SensorSample")
                        ));
                    }
                }
            }
            // Anchors: `#sensorsample-2208-bytes--struct-…`
            for (at, _) in line.match_indices("-bytes--struct-") {
                let head = &line[..at];
                let Some(hash) = head.rfind('#') else { continue };
                if let Some((t, num)) = head[hash + 1..].split_once('-')
                    && let (Some(size), Some(num)) = (size_of(t), number(num))
                {
                    checked += 1;
                    if size != num {
                        bad.push(format!("{shown}:{}: anchor #{t}-{num}-bytes: `{t}` is {size} bytes", n + 1));
                    }
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    assert!(checked >= 5, "the check found only {checked} sizes in the pages: is it still reading them?");
}

/// docs/monte-carlo.md's Kubernetes Indexed Job (not run on a cluster here): its container's
/// command, run as the pod's `/bin/sh -c` would run it for index 0 (with a smaller `--runs`),
/// writes shard 1 of 8 of the study the page names.
#[test]
fn the_kubernetes_indexed_job_of_the_monte_carlo_page_runs_shard_one() {
    let page = std::fs::read_to_string(repo().join("docs/monte-carlo.md")).expect("page");
    let from = page.find("```yaml\n").expect("the manifest");
    let manifest = &page[from + 8..];
    let manifest = &manifest[..manifest.find("```").expect("its end")];
    for want in ["kind: Job", "completionMode: Indexed", "completions: 8", "restartPolicy: Never"] {
        assert!(manifest.contains(want), "{want:?} not in the manifest");
    }
    // The folded scalar (`>-`) under `args:` is one line of the lines below it.
    let lines: Vec<&str> = manifest.lines().collect();
    let at = lines.iter().position(|l| l.trim() == "- >-").expect("the folded command");
    let indent = lines[at + 1].len() - lines[at + 1].trim_start().len();
    let command: Vec<&str> = lines[at + 1..]
        .iter()
        .take_while(|l| l.len() - l.trim_start().len() == indent && !l.trim().is_empty())
        .map(|l| l.trim())
        .collect();
    let command = command.join(" ");
    assert!(command.starts_with("swarm mc fig10 --runs 1000"), "{command}");
    let d = tmp();
    let bin = swarm_exe().parent().expect("bin").to_path_buf();
    let o = std::process::Command::new("/bin/sh")
        .arg("-c")
        .arg(command.replace("--runs 1000", "--runs 16"))
        .current_dir(d.path())
        .env("JOB_COMPLETION_INDEX", "0")
        .env("PATH", format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default()))
        .output()
        .expect("sh");
    assert!(o.status.success(), "{command}: {}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("shards/1/conditions.json")).expect("shard 1's conditions.json"),
    )
    .expect("json");
    assert_eq!(json["shard"]["index"], 1);
    assert_eq!(json["shard"]["count"], 8);
}

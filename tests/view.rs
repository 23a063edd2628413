//! The browser viewer end to end in headless Chromium: the page loads without console errors,
//! shows every MRV at t = 0 and at the end, and its time slider moves them. A screenshot is kept
//! in `target/tmp/viewer.png`.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::{summary, swarm_ok, tmp};

fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"].iter().map(PathBuf::from).find(|p| p.exists())
}

fn headless(chrome: &Path, profile: &Path) -> Command {
    let mut c = Command::new(chrome);
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--enable-logging=stderr",
        "--v=0",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    c
}

/// Loads `page?selftest` in headless Chromium and returns the page's self-test report and
/// Chromium's log.
fn selftest(chrome: &Path, profile: &Path, page: &Path) -> (serde_json::Value, String) {
    selftest_at(chrome, profile, page, "")
}

/// [`selftest`] with more of the page's query options (`&end&hover=3`).
fn selftest_at(chrome: &Path, profile: &Path, page: &Path, more: &str) -> (serde_json::Value, String) {
    let dom = headless(chrome, profile)
        .args(["--virtual-time-budget=15000", "--dump-dom"])
        .arg(format!("file://{}?selftest{more}", page.display()))
        .output()
        .expect("chromium");
    let text = String::from_utf8_lossy(&dom.stdout);
    let log = String::from_utf8_lossy(&dom.stderr).into_owned();
    let start = text
        .find("<pre id=\"selftest\">")
        .map(|i| i + "<pre id=\"selftest\">".len())
        .unwrap_or_else(|| panic!("no selftest in DOM:\n{log}"));
    let end = text[start..].find("</pre>").expect("end of selftest") + start;
    let report = serde_json::from_str(&text[start..end].replace("&quot;", "\""))
        .unwrap_or_else(|e| panic!("{e}: {}", &text[start..end]));
    (report, log)
}

/// `swarm sim fig10 --variant cooperation --set …` into `out`, then `swarm view out`: the page.
fn sim_and_view(cwd: &Path, set: &[&str], out: &str) -> PathBuf {
    let mut args = vec!["sim", "fig10", "--variant", "cooperation", "--out", out, "-q"];
    for s in set {
        args.extend(["--set", s]);
    }
    swarm_ok(cwd, &args);
    let o = swarm_ok(cwd, &["view", out]);
    cwd.join(String::from_utf8_lossy(&o.stdout).trim()).canonicalize().expect("view.html")
}

#[test]
fn viewer_shows_every_mrv_and_its_slider_moves_them() {
    let Some(chrome) = chromium() else {
        assert!(std::env::var("CI").is_err(), "CI must have Debian's chromium (installed by .ci/run)");
        eprintln!("skipped: no chromium (apt-get install chromium), the viewer test needs it");
        return;
    };
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--out", "o", "-q"]);
    let out = swarm_ok(d.path(), &["view", "o"]);
    let page = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim().to_string());
    let page = d.path().join(page).canonicalize().expect("view.html");
    let html = std::fs::read_to_string(&page).expect("read view.html");
    assert!(!html.contains("http://") && !html.contains("https://"), "the page must not reach the network");

    let profile = d.path().join("profile");
    let (report, log) = selftest(&chrome, &profile, &page);
    assert_eq!(report["runs"], 2, "{report}");
    assert_eq!(report["n"], 40);
    assert_eq!(report["drawn_first"], 40, "{report}");
    assert_eq!(report["drawn_end"], 40, "{report}");
    assert!(report["moved"].as_u64().is_some_and(|m| m >= 20), "the slider moved too few MRVs: {report}");
    assert!(
        report["touching_end"].as_u64().is_some_and(|n| n >= 1),
        "the report's law ends with bodies touching: {report}"
    );
    assert_eq!(report["errors"], serde_json::json!([]), "page errors: {report}");
    let console_errors: Vec<&str> =
        log.lines().filter(|l| l.contains("CONSOLE") && (l.contains("ERROR") || l.contains("Uncaught"))).collect();
    assert!(console_errors.is_empty(), "console errors: {console_errors:?}");

    // With the safety filter the page counts no pair touching at the end (and draws the kept
    // distance): the same count as the world's accounting.
    let safe = sim_and_view(d.path(), &["control.safety=barrier", "control.repulsion_model=contact"], "safe");
    let (safe_report, _) = selftest(&chrome, &profile, &safe);
    assert_eq!(safe_report["touching_end"], 0, "{safe_report}");
    assert_eq!(safe_report["errors"], serde_json::json!([]), "page errors: {safe_report}");
    assert_eq!(report["hypotheses_end"], 0, "the EKF sends no hypotheses: {report}");
    assert_eq!(report["liars"], serde_json::json!([]), "{report}");

    // The byzantine MRVs are ringed and named in the legend: those of summary.json.
    let liars = sim_and_view(d.path(), &["faults.byzantine_count=3"], "liars");
    let (liars_report, _) = selftest(&chrome, &profile, &liars);
    let ids = summary(&d.path().join("liars"))["result"]["faults"]["byzantine_ids"].clone();
    assert_eq!(ids.as_array().map(Vec::len), Some(3), "{ids}");
    assert_eq!(liars_report["liars"], ids, "{liars_report}");
    assert_eq!(liars_report["legend_names_liars"], true, "{liars_report}");

    // Messages (relay): each delivery of the tick is a link, and the panel shows what the MRV
    // under the pointer sent and received (here MRV 0 at the end, named by the query).
    swarm_ok(d.path(), &["sim", "relay", "--variant", "relay", "--out", "relay", "-q"]);
    let o = swarm_ok(d.path(), &["view", "relay"]);
    let relay = d.path().join(String::from_utf8_lossy(&o.stdout).trim()).canonicalize().expect("view.html");
    let (relay_report, _) = selftest_at(&chrome, &profile, &relay, "&end&hover=0");
    assert!(relay_report["message_links_end"].as_u64().is_some_and(|n| n >= 40), "{relay_report}");
    let panel = relay_report["message_panel"].as_str().unwrap_or("");
    assert!(panel.starts_with("MRV 0 sent: ") && panel.contains("received"), "{relay_report}");
    assert_eq!(relay_report["errors"], serde_json::json!([]), "page errors: {relay_report}");

    // A Gaussian sum's hypotheses are drawn as ghosts (on by default for such a run).
    let gsf = sim_and_view(d.path(), &["measurement=partial", "estimator.kind=gsf"], "gsf");
    let (gsf_report, _) = selftest(&chrome, &profile, &gsf);
    assert!(gsf_report["hypotheses_end"].as_u64().is_some_and(|n| n >= 40), "{gsf_report}");
    assert!(gsf_report["ghosts_drawn"].as_u64().is_some_and(|n| n >= 40), "{gsf_report}");
    assert_eq!(gsf_report["errors"], serde_json::json!([]), "page errors: {gsf_report}");

    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("viewer.png");
    let _ = std::fs::remove_file(&shot);
    let s = headless(&chrome, &profile)
        .args(["--virtual-time-budget=15000", "--window-size=1200,900", "--hide-scrollbars"])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}?selftest&end", page.display()))
        .output()
        .expect("chromium screenshot");
    assert!(shot.exists(), "no screenshot: {}", String::from_utf8_lossy(&s.stderr));
    eprintln!("viewer screenshot: {}", shot.display());
}

/// Issue 55: the viewer charts the values the MRV under the pointer (or `?mrv=I`) declared of its
/// own, and its legend names the agent's own mode: a run of
/// `examples/python/relay_telemetry_agent.py`, in Chromium.
#[test]
fn the_viewer_charts_an_agents_own_values_and_names_its_mode() {
    let Some(chrome) = chromium() else {
        assert!(std::env::var("CI").is_err(), "CI must have Debian's chromium (installed by .ci/run)");
        eprintln!("skipped: no chromium (apt-get install chromium), the viewer test needs it");
        return;
    };
    let Some(py) = crate::python::python() else { return };
    let d = tmp();
    let g = crate::util::RunGuard::new();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let own = format!("{} {}", py.display(), repo.join("examples/python/relay_telemetry_agent.py").display());
    let args = ["run", "relay", "--variant", "relay", "--set", "duration=60", "--run", &g.id, "--out", "own", "-q"];
    swarm_ok(d.path(), &[&args[..], &["--agent-command", &own]].concat());
    g.assert_clean();
    let o = swarm_ok(d.path(), &["view", "own"]);
    let page = d.path().join(String::from_utf8_lossy(&o.stdout).trim()).canonicalize().expect("view.html");
    let profile = tmp();
    let (report, log) = selftest_at(&chrome, profile.path(), &page, "&end&mrv=3");
    assert_eq!(report["errors"], serde_json::json!([]), "{log}");
    assert_eq!(report["chart_values"], serde_json::json!(["hops", "following", "nearest"]), "{report}");
    assert_eq!(report["chart_mrv"], 3);
    // `nearest` at every frame at least, and the hop count wherever MRV 3 had one.
    let frames = report["frames"].as_u64().unwrap();
    assert!(report["chart_points"].as_u64().unwrap() > frames, "{report}");
    // Without an MRV chosen there is no chart; a run without values has none either.
    let (plain, _) = selftest_at(&chrome, profile.path(), &page, "&end");
    assert_eq!(plain["chart_points"], 0, "{plain}");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains(r#""searching","follows_relay""#), "the legend's names include the agent's own mode");
}

//! Issue 56: `swarm mc --submit parallel` (GNU parallel over this machine's cores, and over
//! `-S :`, parallel's name for this machine as a host) and `swarm mc status`; the refusals of the
//! submission flags. Outside CI a machine without GNU parallel skips with a message.

use std::path::Path;
use std::process::Command;

use crate::util::{stderr, swarm, swarm_exe, swarm_ok, tmp};

const STUDY: [&str; 6] = ["mc", "fig10", "--runs", "6", "--sweep", "sensing.target_range=100,150"];

fn have_parallel() -> bool {
    let found = Command::new("parallel").arg("--version").output().is_ok_and(|o| o.status.success());
    if !found {
        assert!(std::env::var("CI").is_err(), "CI must have GNU parallel (Debian: parallel)");
        eprintln!("skipped: the GNU parallel test needs `parallel` on PATH (Debian: apt-get install parallel)");
    }
    found
}

fn same_files(a: &Path, b: &Path) {
    for f in ["runs.csv", "conditions.csv", "comparisons.csv", "arrival_curves.png", "arrivals_hist.png"] {
        let x = std::fs::read(a.join(f)).unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display()));
        let y = std::fs::read(b.join(f)).unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display()));
        assert!(x == y, "{f}: the merge of the shards differs from the unsharded study");
    }
}

fn status(cwd: &Path, dir: &str) -> String {
    String::from_utf8_lossy(&swarm_ok(cwd, &["mc", "status", dir]).stdout).into_owned()
}

#[test]
fn submit_parallel_merges_to_the_unsharded_bytes_and_a_lost_shard_is_named_and_run_again() {
    if !have_parallel() {
        return;
    }
    let d = tmp();
    let mut whole = STUDY.to_vec();
    whole.extend(["--out", "unsharded", "-q"]);
    swarm_ok(d.path(), &whole);
    let mut args = STUDY.to_vec();
    args.extend(["--submit", "parallel", "--shards", "3", "--hosts", ":", "--out", "study", "-q"]);
    swarm_ok(d.path(), &args);
    same_files(&d.path().join("study"), &d.path().join("unsharded"));
    let st = status(d.path(), "study");
    assert!(st.contains("shard   3/3  done") && st.contains("merge: done"), "{st}");
    // A shard lost (its folder and log gone): named by status and by merge, run again alone.
    let shards = d.path().join("study-shards");
    std::fs::remove_dir_all(shards.join("shard-2")).expect("shard-2");
    std::fs::remove_file(shards.join("logs/shard-2.out")).expect("its log");
    let st = status(d.path(), "study-shards");
    assert!(st.contains("shard   2/3  missing") && st.contains("run shard 2 again with:"), "{st}");
    let again = st.lines().last().expect("the command").trim().to_string();
    assert!(again.ends_with("parallel.sh 2"), "{again}");
    let m = swarm(d.path(), &["mc", "merge", "study-shards", "--out", "merged"]);
    assert_eq!(m.status.code(), Some(2), "merge of 2 of 3 shards: {}", stderr(&m));
    let err = stderr(&m);
    assert!(err.contains("2 of 3 shards are done; not merging") && err.contains("shard 2/3: missing"), "{err}");
    assert!(!d.path().join("merged").exists());
    std::fs::remove_dir_all(d.path().join("study")).expect("the old merge");
    let bin = swarm_exe().parent().expect("bin").to_path_buf();
    let o = Command::new("bash")
        .arg("-c")
        .arg(&again)
        .current_dir(d.path())
        .env("PATH", format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default()))
        .output()
        .expect("bash");
    assert!(o.status.success(), "{again}: {}", String::from_utf8_lossy(&o.stderr));
    same_files(&d.path().join("study"), &d.path().join("unsharded"));
}

#[test]
fn the_submission_flags_are_refused_where_they_mean_nothing_and_a_dry_run_writes_the_scripts() {
    let d = tmp();
    let refused = |extra: &[&str], want: &str| {
        let mut args = STUDY.to_vec();
        args.extend(extra);
        let o = swarm(d.path(), &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(want), "{extra:?}: {want:?} not in {err}");
    };
    refused(&["--shards", "2"], "--shards: only with --submit slurm|parallel");
    refused(&["--partition", "short"], "--partition: only with --submit");
    refused(&["--submit", "slurm"], "--submit slurm: expected --shards N");
    refused(&["--submit", "slurm", "--shards", "2", "--shard", "1/2"], "--shard with --submit");
    refused(&["--submit", "slurm", "--shards", "2", "--hosts", "a,b"], "--hosts: only with --submit parallel");
    refused(&["--submit", "parallel", "--shards", "2", "--time", "1:00"], "--time: only with --submit slurm");
    refused(
        &["--submit", "slurm", "--shards", "2", "--sbatch-arg", "--mail-user me"],
        "--sbatch-arg \"--mail-user me\"",
    );
    refused(&["--submit", "slurm", "--shards", "7", "--dry-run"], "--shards 7 with --runs 6: expected at most 6");
    refused(&["--submit", "slurm", "--shards", "2", "--sweep", "nope=1"], "nope");
    // Without sbatch on PATH: said, with the way out.
    let mut args = STUDY.to_vec();
    args.extend(["--submit", "slurm", "--shards", "2"]);
    let o = Command::new(swarm_exe())
        .args(&args)
        .current_dir(d.path())
        .env("PATH", "/nonexistent")
        .output()
        .expect("swarm");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("`sbatch` is not on PATH") && err.contains("--dry-run"), "{err}");
    assert!(!d.path().join("out/mc-fig10-1-shards").exists(), "a refused submission left its folder");
    // A dry run writes the scripts and submits nothing; a second submission is refused.
    args.extend(["--dry-run", "--sbatch-arg=--mail-type=END", "--partition", "short"]);
    let o = swarm_ok(d.path(), &args);
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing submitted"));
    let dir = d.path().join("out/mc-fig10-1-shards");
    let script = std::fs::read_to_string(dir.join("shards.sh")).expect("shards.sh");
    assert!(script.starts_with("#!/bin/bash\n"), "{script}");
    assert!(script.contains("#SBATCH --mail-type=END\n") && script.contains("#SBATCH --partition=short\n"), "{script}");
    assert!(dir.join("merge.sh").is_file() && dir.join("submission.json").is_file());
    let st = status(d.path(), "out/mc-fig10-1");
    assert!(st.contains("shard   1/2  missing") && st.contains("merge: not run"), "{st}");
    let o = swarm(d.path(), &args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("holds a submission already"), "{}", stderr(&o));
    // The script refuses an index out of range, naming it.
    let o = Command::new("bash").arg(dir.join("shards.sh")).arg("9").output().expect("bash");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 9: expected 1..2"));
    // status of a folder that is no submission: named.
    let o = swarm(d.path(), &["mc", "status", "."]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("expected the folder that `swarm mc --submit` wrote"), "{}", stderr(&o));
}

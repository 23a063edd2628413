//! Emits `MRV_BUILD_ID`: a hash of every workspace source file, the lock file and the profile,
//! so that a world and an agent from different builds refuse each other.

use std::fs;
use std::path::Path;

fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *hash ^= u64::from(*b);
        *hash = hash.wrapping_mul(0x100_0000_01b3);
    }
}

fn walk(dir: &Path, files: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, files);
        } else if p.extension().is_some_and(|x| x == "rs" || x == "toml") {
            files.push(p);
        }
    }
}

fn main() {
    let mut files = Vec::new();
    // This crate sits one below the workspace root; the hash is over the whole workspace.
    let root = Path::new("..");
    for dir in
        ["src", "model/src", "agents/src", "world/src", "ipc/src", "base/src", "runtime/src", "remote/src", "scenarios"]
    {
        println!("cargo:rerun-if-changed=../{dir}");
        walk(&root.join(dir), &mut files);
    }
    for f in [
        "Cargo.toml",
        "Cargo.lock",
        "model/Cargo.toml",
        "agents/Cargo.toml",
        "world/Cargo.toml",
        "ipc/Cargo.toml",
        "base/Cargo.toml",
        "runtime/Cargo.toml",
        "remote/Cargo.toml",
    ] {
        println!("cargo:rerun-if-changed=../{f}");
        files.push(root.join(f));
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        fnv1a(&mut h, f.to_string_lossy().as_bytes());
        if let Ok(bytes) = fs::read(f) {
            fnv1a(&mut h, &bytes);
        }
    }
    fnv1a(&mut h, std::env::var("PROFILE").unwrap_or_default().as_bytes());
    println!("cargo:rustc-env=MRV_BUILD_ID={h:016x}");
}

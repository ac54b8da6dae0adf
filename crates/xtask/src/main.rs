//! Project automation, in the manner of `cargo xtask` (matklad's convention):
//! one Rust program, no shell scripts, so that a fresh machine needs only cargo.
//!
//! ```text
//! cargo xtask serve [--port N]   build the explorer and serve it with the bridge
//! cargo xtask test               install what is missing, then run every test stage
//! cargo xtask bench              run the benchmarks
//! cargo xtask dist               release builds under dist/
//! ```

mod stages;
mod tools;
mod web;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = repo_root();
    let result = match args.first().map(String::as_str) {
        Some("serve") => serve(&root, &args[1..]),
        Some("test") => stages::test(&root),
        Some("bench") => bench(&root),
        Some("dist") => dist(&root),
        _ => {
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `test` has already printed its summary, which must stay the
            // last line; it fails with an empty message.
            if !e.is_empty() {
                eprintln!("xtask: {e}");
            }
            ExitCode::FAILURE
        }
    }
}

const USAGE: &str =
    "usage: cargo xtask <serve [--port N] [--listen ADDR] [bridge options] | test | bench | dist>";

/// Errors of the xtask are human-readable sentences.
pub type Result<T = ()> = std::result::Result<T, String>;

/// The workspace root: two levels above this crate's manifest.
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("crates/xtask lives two levels below the workspace root")
        .to_path_buf()
}

/// `cargo xtask serve`: the explorer with the bridge and a simulated instrument,
/// on 127.0.0.1:8080 by default. Extra arguments (`--port`, `--listen`,
/// `--profile`, …) go to the bridge.
fn serve(root: &Path, bridge_args: &[String]) -> Result {
    tools::ensure_wasm_toolchain(root)?;
    web::build_pkg(root, web::Profile::Release)?;
    let bridge = web::build_bridge(root, web::Profile::Release)?;
    let given = |flag: &str| {
        bridge_args
            .iter()
            .any(|a| a == flag || a.starts_with(&format!("{flag}=")))
    };
    let mut args = vec!["--root".to_string(), root.display().to_string()];
    if !given("--port") {
        args.extend(["--port".to_string(), "8080".to_string()]);
    }
    // The simulated instrument unless a real one is described by a profile.
    if !given("--profile") && !given("--simulate") {
        args.push("--simulate".to_string());
    }
    // Scans of a development session stay out of the source tree.
    if !given("--data-dir") {
        let scans = web::target_dir(root).join("scans");
        args.extend(["--data-dir".to_string(), scans.display().to_string()]);
    }
    args.extend(bridge_args.iter().cloned());
    println!("xtask: starting {} {}", bridge.display(), args.join(" "));
    let status = std::process::Command::new(&bridge)
        .args(&args)
        .status()
        .map_err(|e| format!("cannot start {}: {e}", bridge.display()))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("the bridge exited with {status}"))
    }
}

/// `cargo xtask bench`: every benchmark of the workspace. The fitter's benchmark
/// compares against SciPy, so SciPy is installed first (best effort: the
/// benchmark itself says when it is missing).
fn bench(root: &Path) -> Result {
    tools::ensure_scipy();
    stages::run_plain(
        root,
        "benchmarks",
        "cargo",
        &["bench", "--workspace", "--exclude", "specula-web"],
    )
}

/// `cargo xtask dist`: release builds of the binaries and the web bundle,
/// collected under `dist/`.
fn dist(root: &Path) -> Result {
    tools::ensure_wasm_toolchain(root)?;
    web::build_pkg(root, web::Profile::Release)?;
    let bridge = web::build_bridge(root, web::Profile::Release)?;
    let dist = root.join("dist");
    let copy = |from: &Path, to: &Path| {
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        std::fs::copy(from, to)
            .map(drop)
            .map_err(|e| format!("copy {} -> {}: {e}", from.display(), to.display()))
    };
    copy(&bridge, &dist.join("specula-bridge"))?;
    copy(&root.join("index.html"), &dist.join("index.html"))?;
    for entry in web::site_files(root)? {
        let rel = entry.strip_prefix(root).map_err(|e| e.to_string())?;
        copy(&entry, &dist.join(rel))?;
    }
    println!("xtask: release build written to {}", dist.display());
    Ok(())
}

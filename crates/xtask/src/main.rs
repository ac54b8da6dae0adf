//! Project automation, in the manner of `cargo xtask` (matklad's convention):
//! one Rust program, no shell scripts, so that a fresh machine needs only cargo.
//!
//! ```text
//! cargo xtask serve [--port N]   build the explorer and serve it with the bridge
//! cargo xtask test               install what is missing, then run every test stage
//! cargo xtask e2e [NAME…]        only the browser tests (files of tests/e2e/ naming NAME)
//! cargo xtask bench              run the benchmarks
//! cargo xtask dist               dist/specula-bridge, the page embedded, and
//!                                dist/specula-explorer.html, the page as one file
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
        Some("e2e") => stages::e2e_only(&root, &args[1..]),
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

const USAGE: &str = "usage: cargo xtask <serve [--port N] [--listen ADDR] [bridge options] | test | e2e [NAME…] | bench | dist>";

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
    )?;
    // The explorer: natively through the workers' entry points, then in headless Chromium.
    stages::run_plain(
        root,
        "explorer (native)",
        "cargo",
        &["bench", "-p", "specula-web", "--bench", "fit"],
    )?;
    stages::browser_bench(root)
}

/// `cargo xtask dist`: `dist/specula-bridge`, one release binary with the
/// page (index.html, the scripts, styles and the wasm bundle) embedded, so a
/// lab PC needs that one file; and `dist/specula-explorer.html`, the explorer
/// as one self-contained HTML file that works opened from disk.
fn dist(root: &Path) -> Result {
    dist_bridge(root)?;
    dist_single_file(root).map(drop)
}

/// `dist/specula-explorer.html` from the `web/pkg/` that [`dist_bridge`]
/// built (see [`web::write_single_file`]). Returns its path.
pub(crate) fn dist_single_file(root: &Path) -> Result<PathBuf> {
    let out = root.join("dist").join("specula-explorer.html");
    let size = web::write_single_file(root, &out)?;
    println!(
        "xtask: {} ({size} bytes; budget {})",
        out.display(),
        web::SINGLE_FILE_BUDGET
    );
    if size > web::SINGLE_FILE_BUDGET {
        return Err(format!(
            "{} is {size} bytes, over its budget of {} bytes",
            out.display(),
            web::SINGLE_FILE_BUDGET
        ));
    }
    Ok(out)
}

/// `dist/specula-bridge` (see [`dist`]). Returns the binary's path.
pub(crate) fn dist_bridge(root: &Path) -> Result<PathBuf> {
    tools::ensure_wasm_toolchain(root)?;
    web::build_pkg(root, web::Profile::Release)?;
    let site = web::stage_site(root)?;
    let bridge = web::build_embedded_bridge(root, &site)?;
    let out = root.join("dist").join("specula-bridge");
    std::fs::create_dir_all(root.join("dist")).map_err(|e| format!("dist/: {e}"))?;
    std::fs::copy(&bridge, &out)
        .map_err(|e| format!("copy {} -> {}: {e}", bridge.display(), out.display()))?;
    println!(
        "xtask: {} (page embedded from {})",
        out.display(),
        site.display()
    );
    Ok(out)
}

//! Installing what the build and the tests need on a fresh machine, and
//! skipping each install when it is already there.

use crate::Result;
use std::path::Path;
use std::process::{Command, Stdio};

const WASM_TARGET: &str = "wasm32-unknown-unknown";

/// Paths of the Debian browsers the tests drive. Nothing is ever downloaded by
/// a test tool: Playwright and wasm-bindgen-test-runner both use Chromium,
/// geckodriver the Firefox below.
pub const CHROMIUM: &str = "/usr/bin/chromium";
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// Debian's Firefox ESR, which the single-file explorer's Firefox test drives
/// through geckodriver (found on PATH, installed by `cargo install`).
pub const FIREFOX: &str = "/usr/bin/firefox-esr";
pub const GECKODRIVER: &str = "geckodriver";

/// Runs a command quietly and returns its stdout when it succeeds.
fn output_of(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program)
        .args(args)
        .stderr(Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

fn run(program: &str, args: &[&str]) -> Result {
    println!("xtask: installing: {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .status()
        .map_err(|e| format!("cannot run {program}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!(
            "`{program} {}` failed with {status}",
            args.join(" ")
        ))
    }
}

/// rustfmt and clippy, which a minimal rustup profile lacks.
pub fn ensure_rust_components() -> Result {
    for (component, probe) in [("rustfmt", "fmt"), ("clippy", "clippy")] {
        if output_of("cargo", &[probe, "--version"]).is_none() {
            run("rustup", &["component", "add", component])?;
        }
    }
    Ok(())
}

/// The wasm target and `wasm-bindgen-cli` at exactly the version of the
/// `wasm-bindgen` crate recorded in Cargo.lock (the two must match, or the
/// generated glue refuses the module).
pub fn ensure_wasm_toolchain(root: &Path) -> Result {
    let installed = output_of("rustup", &["target", "list", "--installed"]).unwrap_or_default();
    if !installed.lines().any(|t| t.trim() == WASM_TARGET) {
        run("rustup", &["target", "add", WASM_TARGET])?;
    }
    let want = locked_version(root, "wasm-bindgen")?;
    let have = output_of("wasm-bindgen", &["--version"]).unwrap_or_default();
    // `wasm-bindgen 0.2.130`
    if have.split_whitespace().nth(1) != Some(want.as_str()) {
        // Without --locked: the registry copy of the CLI's lock file names
        // transitive versions the registry mirror may not carry.
        run(
            "cargo",
            &[
                "install",
                "wasm-bindgen-cli",
                "--version",
                &format!("={want}"),
                "--force",
            ],
        )?;
    }
    Ok(())
}

/// `wasm-pack`, the tool users run the web crate's browser tests with
/// (`wasm-pack test --headless --chrome web`); it finds the matching
/// `wasm-bindgen` and Debian's ChromeDriver on PATH instead of downloading.
pub fn ensure_wasm_pack() -> Result {
    if output_of("wasm-pack", &["--version"]).is_some() {
        return Ok(());
    }
    run("cargo", &["install", "wasm-pack"])
}

/// The version of a package as Cargo.lock records it.
pub fn locked_version(root: &Path, package: &str) -> Result<String> {
    let lock_path = root.join("Cargo.lock");
    let lock = std::fs::read_to_string(&lock_path).map_err(|e| {
        format!(
            "{}: {e} (run `cargo generate-lockfile`)",
            lock_path.display()
        )
    })?;
    let name_line = format!("name = \"{package}\"");
    let mut lines = lock.lines();
    while let Some(line) = lines.next() {
        if line.trim() == name_line {
            if let Some(version) = lines
                .next()
                .and_then(|l| l.trim().strip_prefix("version = \""))
            {
                return Ok(version.trim_end_matches('"').to_string());
            }
        }
    }
    Err(format!(
        "{}: no package `{package}` (is it a dependency?)",
        lock_path.display()
    ))
}

/// Debian's Chromium and ChromeDriver, via apt-get when absent.
pub fn ensure_browser() -> Result {
    if Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists() {
        return Ok(());
    }
    apt_install(&["chromium", "chromium-driver"])
}

/// Debian's Firefox ESR (via apt-get) and geckodriver, the WebDriver server the
/// Firefox test drives it through. Debian bookworm packages no geckodriver, so it
/// comes from crates.io by `cargo install` (a build of several minutes, once); it
/// drives the Debian binary, never a downloaded one.
pub fn ensure_firefox() -> Result {
    if !Path::new(FIREFOX).exists() {
        apt_install(&["firefox-esr"])?;
    }
    if output_of(GECKODRIVER, &["--version"]).is_some() {
        return Ok(());
    }
    // The versions its lock file names, when the registry has them all.
    if let Err(e) = run("cargo", &["install", "geckodriver", "--locked"]) {
        eprintln!("xtask: {e}; trying again without --locked");
        run("cargo", &["install", "geckodriver"])?;
    }
    if output_of(GECKODRIVER, &["--version"]).is_none() {
        return Err(
            "geckodriver is installed but does not run from PATH (is ~/.cargo/bin on PATH?)"
                .to_string(),
        );
    }
    Ok(())
}

fn apt_install(packages: &[&str]) -> Result {
    run("apt-get", &["update"])?;
    let mut args = vec!["install", "-y", "--no-install-recommends"];
    args.extend(packages);
    println!("xtask: installing: apt-get {}", args.join(" "));
    let status = Command::new("apt-get")
        .args(&args)
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()
        .map_err(|e| format!("cannot run apt-get: {e}"))?;
    if !status.success() {
        return Err(format!(
            "apt-get install {} failed with {status}",
            packages.join(" ")
        ));
    }
    Ok(())
}

/// The browser tests' npm packages, from the committed `tests/package-lock.json`.
/// `npm ci` runs again only when the lock file changed since the last install.
pub fn ensure_npm_packages(root: &Path) -> Result {
    let tests = root.join("tests");
    let lock = std::fs::read(tests.join("package-lock.json"))
        .map_err(|e| format!("tests/package-lock.json: {e}"))?;
    let stamp = tests.join("node_modules").join(".specula-lock");
    if std::fs::read(&stamp).ok().as_deref() == Some(lock.as_slice()) {
        return Ok(());
    }
    println!("xtask: installing: npm ci (tests/)");
    let status = Command::new("npm")
        .args(["ci", "--no-audit", "--no-fund"])
        .current_dir(&tests)
        // playwright-core never downloads a browser; say so anyway.
        .env("PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD", "1")
        .status()
        .map_err(|e| format!("cannot run npm: {e}"))?;
    if !status.success() {
        return Err(format!("npm ci in tests/ failed with {status}"));
    }
    std::fs::write(&stamp, &lock).map_err(|e| format!("{}: {e}", stamp.display()))
}

/// SciPy and pandas for the comparison benchmarks (the fitter, the CSV parser).
/// Best effort: without them the benchmarks report them missing instead of
/// failing.
pub fn ensure_scipy() {
    let probe = ["-c", "import scipy, numpy, pandas"];
    if output_of("python3", &probe).is_some() {
        return;
    }
    if let Err(e) = run(
        "python3",
        &[
            "-m", "pip", "install", "--quiet", "scipy", "numpy", "pandas",
        ],
    ) {
        eprintln!("xtask: {e}; the SciPy and pandas comparisons will be skipped");
    }
}

//! `cargo xtask test`: every stage, announced by name, with one tally of
//! every test of every stage. The last line printed is `N passed, N failed`.
//!
//! Counting: a lint stage (fmt, clippy) is one check; a cargo test stage
//! counts the `test result:` lines of libtest and wasm-bindgen-test-runner; the
//! browser stage counts the TAP summary of `node --test`. A stage that fails
//! without reporting a failed test (a compile error, a crash) counts as one
//! failure, so a broken stage can never read as green.

use crate::{Result, tools, web};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

#[derive(Debug, Default)]
struct Tally {
    passed: u64,
    failed: u64,
    failed_stages: Vec<String>,
    /// When the stage being run began (set by [`Tally::begin`]).
    began: Option<std::time::Instant>,
    /// Each stage's wall time, in the order run.
    durations: Vec<(String, std::time::Duration)>,
}

/// What one stage's output said about its tests.
#[derive(Debug, Default, PartialEq, Eq)]
struct Counts {
    passed: u64,
    failed: u64,
}

impl Tally {
    /// Announces a stage by name and starts its clock.
    fn begin(&mut self, stage: &str, what: &str) {
        println!("\n==> stage {stage}: {what}");
        self.began = Some(std::time::Instant::now());
    }

    fn record(&mut self, stage: &str, success: bool, counts: Counts) {
        if let Some(t0) = self.began.take() {
            let d = t0.elapsed();
            println!("==> stage {stage}: {:.1} s", d.as_secs_f64());
            self.durations.push((stage.to_string(), d));
        }
        self.passed += counts.passed;
        self.failed += counts.failed;
        if !success {
            if counts.failed == 0 {
                self.failed += 1;
            }
            self.failed_stages.push(stage.to_string());
        }
    }
}

/// Runs a command, streaming its stdout through while parsing it.
/// Returns whether it succeeded and what its output counted.
fn run_counted(
    root: &Path,
    program: &str,
    args: &[&str],
    envs: &[(&str, String)],
    parse: fn(&str, &mut Counts),
) -> (bool, Counts) {
    let mut counts = Counts::default();
    let child = Command::new(program)
        .args(args)
        .envs(envs.iter().map(|(k, v)| (*k, v.as_str())))
        .current_dir(root)
        .stdout(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(child) => child,
        Err(e) => {
            eprintln!("xtask: cannot run {program}: {e}");
            return (false, counts);
        }
    };
    if let Some(stdout) = child.stdout.take() {
        for line in BufReader::new(stdout)
            .lines()
            .map_while(std::io::Result::ok)
        {
            println!("{line}");
            parse(&line, &mut counts);
        }
    }
    let success = child.wait().map(|s| s.success()).unwrap_or(false);
    (success, counts)
}

/// libtest and wasm-bindgen-test-runner both end each binary with
/// `test result: ok. 12 passed; 0 failed; 0 ignored; ...`.
fn parse_libtest(line: &str, counts: &mut Counts) {
    let Some(rest) = line.trim().strip_prefix("test result: ") else {
        return;
    };
    for part in rest.split(';') {
        let words: Vec<&str> = part.split_whitespace().collect();
        let number = |i: usize| words.get(i).and_then(|w| w.parse::<u64>().ok());
        match words.as_slice() {
            [.., _, "passed"] => counts.passed += number(words.len() - 2).unwrap_or(0),
            [.., _, "failed"] => counts.failed += number(words.len() - 2).unwrap_or(0),
            _ => {}
        }
    }
}

/// `node --test --test-reporter=tap` ends with `# pass N` and `# fail N`.
fn parse_tap(line: &str, counts: &mut Counts) {
    let line = line.trim();
    if let Some(n) = line.strip_prefix("# pass ") {
        counts.passed += n.trim().parse::<u64>().unwrap_or(0);
    } else if let Some(n) = line.strip_prefix("# fail ") {
        counts.failed += n.trim().parse::<u64>().unwrap_or(0);
    }
}

fn parse_nothing(_: &str, _: &mut Counts) {}

/// A command whose only outcome is its exit status (a lint, a build).
fn check(tally: &mut Tally, root: &Path, stage: &str, args: &[&str]) {
    tally.begin(stage, &format!("cargo {}", args.join(" ")));
    let (success, _) = run_counted(root, "cargo", args, &[], parse_nothing);
    let counts = if success {
        Counts {
            passed: 1,
            failed: 0,
        }
    } else {
        Counts::default()
    };
    tally.record(stage, success, counts);
}

fn wasm_test_env() -> Vec<(&'static str, String)> {
    vec![
        (
            "CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER",
            "wasm-bindgen-test-runner".to_string(),
        ),
        ("CHROMEDRIVER", tools::CHROMEDRIVER.to_string()),
        // wasm-bindgen-test-runner: headless Chrome, never a downloaded one.
        ("WASM_BINDGEN_TEST_TIMEOUT", "120".to_string()),
    ]
}

pub fn test(root: &Path) -> Result {
    let mut tally = Tally::default();
    tally.begin("setup", "install what is missing");
    let setup = tools::ensure_rust_components()
        .and_then(|()| tools::ensure_wasm_toolchain(root))
        .and_then(|()| tools::ensure_wasm_pack())
        .and_then(|()| tools::ensure_browser())
        .and_then(|()| tools::ensure_firefox())
        .and_then(|()| tools::ensure_npm_packages(root));
    if let Err(e) = setup {
        eprintln!("xtask: setup: {e}");
        tally.record("setup", false, Counts::default());
        return finish(&tally);
    }
    tally.record("setup", true, Counts::default());

    lints(&mut tally, root);

    let args = ["test", "--workspace", "--no-fail-fast"];
    tally.begin("test", &format!("cargo {}", args.join(" ")));
    let (ok, counts) = run_counted(root, "cargo", &args, &[], parse_libtest);
    tally.record("test", ok, counts);

    // The fitter's in-browser suite, `crates/fit/tests/wasm.rs`, through
    // cargo and wasm-bindgen-test-runner.
    let args = [
        "test",
        "--no-fail-fast",
        "--target",
        "wasm32-unknown-unknown",
        "-p",
        "specula-fit",
        "--test",
        "wasm",
    ];
    tally.begin(
        "wasm",
        &format!(
            "cargo {} (wasm-bindgen-test in headless Chromium)",
            args.join(" ")
        ),
    );
    let (ok, counts) = run_counted(root, "cargo", &args, &wasm_test_env(), parse_libtest);
    tally.record("wasm", ok, counts);

    // The web crate's suites, exactly as a user runs them: every test target
    // of `web/` (its `tests/wasm.rs` runs in headless Chromium).
    let args = [
        "test",
        "--headless",
        "--chrome",
        "--chromedriver",
        tools::CHROMEDRIVER,
        "web",
    ];
    tally.begin("wasm-pack", &format!("wasm-pack {}", args.join(" ")));
    let (ok, counts) = run_counted(root, "wasm-pack", &args, &wasm_test_env(), parse_libtest);
    tally.record("wasm-pack", ok, counts);

    ts_check(&mut tally, root);

    tally.begin(
        "e2e",
        "Playwright (playwright-core, Debian Chromium) against a bridge; the single \
         file from file:// in Debian Firefox ESR through geckodriver",
    );
    match e2e(root, &[]) {
        Ok((ok, counts)) => tally.record("e2e", ok, counts),
        Err(e) => {
            eprintln!("xtask: e2e: {e}");
            tally.record("e2e", false, Counts::default());
        }
    }

    tally.begin(
        "dist",
        "cargo xtask dist, then the one-file bridge serves its embedded page and the single-file explorer is self-contained",
    );
    match dist_smoke(root) {
        Ok(counts) => {
            let ok = counts.failed == 0;
            tally.record("dist", ok, counts);
        }
        Err(e) => {
            eprintln!("xtask: dist: {e}");
            tally.record("dist", false, Counts::default());
        }
    }

    finish(&tally)
}

/// fmt, then clippy natively and for wasm32 (one check each).
fn lints(tally: &mut Tally, root: &Path) {
    check(tally, root, "fmt", &["fmt", "--all", "--check"]);
    check(
        tally,
        root,
        "clippy",
        &[
            "clippy",
            "--workspace",
            "--all-targets",
            "--",
            "-D",
            "warnings",
        ],
    );
    // The crates that run in the browser, linted for wasm32: the libraries,
    // plus the in-browser test suites of the two crates that have them (the
    // others' native test dependencies, such as proptest, do not build there).
    check(
        tally,
        root,
        "clippy-wasm",
        &[
            "clippy",
            "-p",
            "specula-web",
            "-p",
            "specula-fit",
            "--target",
            "wasm32-unknown-unknown",
            "--lib",
            "--tests",
            "--",
            "-D",
            "warnings",
        ],
    );
    check(
        tally,
        root,
        "clippy-wasm-libs",
        &[
            "clippy",
            "-p",
            "specula-brdf",
            "-p",
            "specula-data",
            "-p",
            "specula-demo",
            "-p",
            "specula-protocol",
            "-p",
            "specula-figures",
            "--target",
            "wasm32-unknown-unknown",
            "--lib",
            "--",
            "-D",
            "warnings",
        ],
    );
}

/// The page's scripts with `// @ts-check`, against the wasm module's
/// declarations generated from the Rust (tests/tsconfig.*.json): one check
/// per project.
fn ts_check(tally: &mut Tally, root: &Path) {
    tally.begin(
        "ts-check",
        "tsc --checkJs: the page's scripts and its workers",
    );
    let built = web::build_pkg(root, web::Profile::Release);
    if let Err(e) = &built {
        eprintln!("xtask: ts-check: {e}");
    }
    let tsc = root.join("tests/node_modules/typescript/bin/tsc");
    let tsc = tsc.to_string_lossy();
    let mut counts = Counts::default();
    for project in ["tests/tsconfig.page.json", "tests/tsconfig.workers.json"] {
        let ok = built.is_ok()
            && run_counted(root, "node", &[&tsc, "-p", project], &[], parse_nothing).0;
        if ok {
            counts.passed += 1;
        } else {
            counts.failed += 1;
        }
    }
    tally.record("ts-check", counts.failed == 0, counts);
}

/// A plain HTTP/1.1 GET on loopback: the status code and the body.
fn http_get(base_url: &str, path: &str) -> Result<(u16, Vec<u8>)> {
    use std::io::{Read, Write};
    let authority = base_url
        .strip_prefix("http://")
        .and_then(|rest| rest.split('/').next())
        .ok_or_else(|| format!("not an http URL: {base_url}"))?;
    let mut stream =
        std::net::TcpStream::connect(authority).map_err(|e| format!("{authority}: {e}"))?;
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .map_err(|e| e.to_string())?;
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n"
    )
    .map_err(|e| e.to_string())?;
    let mut response = Vec::new();
    stream
        .read_to_end(&mut response)
        .map_err(|e| e.to_string())?;
    let split = response
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or("no end of headers in the response")?;
    let head = String::from_utf8_lossy(&response[..split]).to_string();
    if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        return Err(format!("GET {path}: chunked response not expected"));
    }
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| format!("GET {path}: bad status line"))?;
    Ok((status, response[split + 4..].to_vec()))
}

/// Builds `dist/specula-bridge`, starts it from an empty directory with no
/// `--root`, and checks that it serves the staged page byte for byte and
/// nothing else.
fn dist_smoke(root: &Path) -> Result<Counts> {
    let binary = crate::dist_bridge(root)?;
    let site = web::target_dir(root).join("site");
    let cwd = std::env::temp_dir().join(format!("specula-dist-{}", std::process::id()));
    std::fs::create_dir_all(&cwd).map_err(|e| format!("{}: {e}", cwd.display()))?;
    let mut command = Command::new(&binary);
    command.current_dir(&cwd);
    let bridge = Bridge::start(command)?;
    let mut counts = Counts::default();
    let mut check = |what: &str, ok: bool| {
        println!("{} dist: {what}", if ok { "ok" } else { "FAILED" });
        if ok {
            counts.passed += 1;
        } else {
            counts.failed += 1;
        }
    };
    for (path, file) in [
        ("/", "index.html"),
        ("/web/app.js", "web/app.js"),
        ("/web/pkg/specula_web.js", "web/pkg/specula_web.js"),
        (
            "/web/pkg/specula_web_bg.wasm",
            "web/pkg/specula_web_bg.wasm",
        ),
    ] {
        let expected = std::fs::read(site.join(file)).map_err(|e| format!("{file}: {e}"))?;
        let got = http_get(&bridge.url, path)?;
        check(
            &format!(
                "GET {path} is the embedded {file} ({} bytes)",
                expected.len()
            ),
            got == (200, expected),
        );
    }
    for path in ["/Cargo.toml", "/web/src/lib.rs", "/web/../Cargo.toml"] {
        let (status, _) = http_get(&bridge.url, path)?;
        check(&format!("GET {path} is 404 (got {status})"), status == 404);
    }
    // The service worker, at the root so that it controls the whole page,
    // carries the staged site's content hash as its cache version.
    let staged_sw = std::fs::read(site.join(web::SERVICE_WORKER))
        .map_err(|e| format!("{}: {e}", web::SERVICE_WORKER))?;
    let version = web::site_version(&site)?;
    check(
        &format!("the staged {} has VERSION {version}", web::SERVICE_WORKER),
        String::from_utf8_lossy(&staged_sw).contains(&format!("const VERSION = '{version}';")),
    );
    let got = http_get(&bridge.url, "/sw.js")?;
    check(
        &format!("GET /sw.js is the embedded {}", web::SERVICE_WORKER),
        got == (200, staged_sw),
    );
    drop(bridge);
    let _ = std::fs::remove_dir_all(&cwd);

    // The single-file explorer: written, self-contained, within budget.
    let written = crate::dist_single_file(root);
    if let Err(e) = &written {
        println!("xtask: {e}");
    }
    check("dist/specula-explorer.html is written", written.is_ok());
    let single = root.join("dist").join("specula-explorer.html");
    match std::fs::read_to_string(&single) {
        Ok(html) => {
            let problems = web::single_file_problems(&html);
            check(
                &format!(
                    "the single file has no src/href to other files ({})",
                    if problems.is_empty() {
                        "none".to_string()
                    } else {
                        problems.join("; ")
                    }
                ),
                problems.is_empty(),
            );
            check(
                "the single file defines SPECULA_INLINE and leaves out offline.js",
                html.contains("window.SPECULA_INLINE = {") && !html.contains("web/offline.js"),
            );
            let size = html.len() as u64;
            check(
                &format!(
                    "the single file is {size} bytes, within its budget of {}",
                    web::SINGLE_FILE_BUDGET
                ),
                size <= web::SINGLE_FILE_BUDGET,
            );
        }
        Err(e) => check(&format!("{}: {e}", single.display()), false),
    }
    Ok(counts)
}

/// Prints the summary, which is always the last line of `cargo xtask test`.
fn finish(tally: &Tally) -> Result {
    println!();
    if !tally.durations.is_empty() {
        let all: f64 = tally.durations.iter().map(|(_, d)| d.as_secs_f64()).sum();
        let each: Vec<String> = tally
            .durations
            .iter()
            .map(|(s, d)| format!("{s} {:.0} s", d.as_secs_f64()))
            .collect();
        println!(
            "stage times: {} (total {:.1} min)",
            each.join(", "),
            all / 60.0
        );
    }
    if !tally.failed_stages.is_empty() {
        println!("failed stages: {}", tally.failed_stages.join(", "));
    }
    println!("{} passed, {} failed", tally.passed, tally.failed);
    if tally.failed_stages.is_empty() && tally.failed == 0 {
        Ok(())
    } else {
        Err(String::new())
    }
}

static NEXT_BRIDGE: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// A bridge started for the browser tests on a free loopback port, stopped
/// when dropped.
struct Bridge {
    child: Child,
    url: String,
}

impl Bridge {
    /// The development bridge: the page from `root`, the simulator on a pty.
    fn start_dev(binary: &Path, root: &Path) -> Result<Bridge> {
        let mut command = Command::new(binary);
        command.arg("--root").arg(root).arg("--simulate");
        Bridge::start(command)
    }

    /// Starts `command` on a free loopback port with a fresh data directory
    /// (scans of an earlier run would show up as interrupted ones) and waits
    /// for its start URL.
    fn start(mut command: Command) -> Result<Bridge> {
        let scans = std::env::temp_dir().join(format!(
            "specula-xtask-{}-{}",
            std::process::id(),
            NEXT_BRIDGE.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        let mut child = command
            .args(["--port", "0", "--listen", "127.0.0.1", "--data-dir"])
            .arg(&scans)
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start the bridge: {e}"))?;
        let stdout = child.stdout.take().ok_or("bridge stdout not captured")?;
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout)
                .lines()
                .map_while(std::io::Result::ok)
            {
                println!("bridge: {line}");
                let _ = tx.send(line);
            }
        });
        let mut bridge = Bridge {
            child,
            url: String::new(),
        };
        loop {
            match rx.recv_timeout(Duration::from_secs(30)) {
                Ok(line) => {
                    if let Some(i) = line.find("http://") {
                        bridge.url = line[i..]
                            .split_whitespace()
                            .next()
                            .unwrap_or("")
                            .to_string();
                        return Ok(bridge);
                    }
                }
                Err(_) => return Err("the bridge did not print its URL within 30 s".to_string()),
            }
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `cargo xtask e2e [NAME…]`: the browser tests alone — those of `tests/e2e/` whose
/// file name contains one of `names` (all when none is given) — with the same build,
/// bridge and environment as the e2e stage of `cargo xtask test`.
pub fn e2e_only(root: &Path, names: &[String]) -> Result {
    let mut tally = Tally::default();
    tools::ensure_wasm_toolchain(root)?;
    tools::ensure_browser()?;
    tools::ensure_firefox()?;
    tools::ensure_npm_packages(root)?;
    tally.begin("e2e", &format!("tests/e2e matching {names:?}"));
    match e2e(root, names) {
        Ok((ok, counts)) => tally.record("e2e", ok, counts),
        Err(e) => {
            eprintln!("xtask: e2e: {e}");
            tally.record("e2e", false, Counts::default());
        }
    }
    finish(&tally)
}

fn e2e(root: &Path, names: &[String]) -> Result<(bool, Counts)> {
    web::build_pkg(root, web::Profile::Release)?;
    // The single-file explorer, for the tests that open it from file:// (in
    // Chromium and in Firefox).
    let single = web::target_dir(root)
        .join("e2e-single")
        .join("specula-explorer.html");
    // A failure here fails that test (the file is missing), not the stage.
    let _ = std::fs::remove_file(&single);
    match web::write_single_file(root, &single) {
        Ok(size) => println!("xtask: {} ({size} bytes)", single.display()),
        Err(e) => eprintln!("xtask: the single-file explorer: {e}"),
    }
    let cli = web::build_cli(root, web::Profile::Debug)?;
    let binary = web::build_bridge(root, web::Profile::Debug)?;
    let bridge = Bridge::start_dev(&binary, root)?;
    let tests_dir = root.join("tests");
    let mut files: Vec<PathBuf> = std::fs::read_dir(tests_dir.join("e2e"))
        .map_err(|e| format!("tests/e2e: {e}"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".test.mjs"))
        .filter(|p| {
            let file = p.file_name().map(|f| f.to_string_lossy().into_owned());
            names.is_empty()
                || names
                    .iter()
                    .any(|n| file.as_deref().is_some_and(|f| f.contains(n.as_str())))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("no tests/e2e/*.test.mjs matches {names:?}"));
    }
    let mut args = vec!["--test".to_string(), "--test-reporter=tap".to_string()];
    args.extend(files.iter().map(|p| p.display().to_string()));
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let envs = [
        ("SPECULA_URL", bridge.url.clone()),
        ("SPECULA_CHROMIUM", tools::CHROMIUM.to_string()),
        ("SPECULA_FIREFOX", tools::FIREFOX.to_string()),
        ("SPECULA_GECKODRIVER", tools::GECKODRIVER.to_string()),
        (
            "SPECULA_E2E_OUT",
            web::target_dir(root).join("e2e").display().to_string(),
        ),
        ("SPECULA_SINGLE_FILE", single.display().to_string()),
        ("SPECULA_CLI", cli.display().to_string()),
        ("SPECULA_BRIDGE", binary.display().to_string()),
    ];
    let result = run_counted(&tests_dir, "node", &args, &envs, parse_tap);
    drop(bridge);
    Ok(result)
}

/// The explorer's browser benchmark (`tests/bench/explorer.mjs`) against a development
/// bridge serving a release build of the page.
pub fn browser_bench(root: &Path) -> Result {
    tools::ensure_browser()?;
    tools::ensure_npm_packages(root)?;
    web::build_pkg(root, web::Profile::Release)?;
    let binary = web::build_bridge(root, web::Profile::Debug)?;
    // The CLI writes the large CSV the bench opens.
    let cli = web::build_cli(root, web::Profile::Release)?;
    let bridge = Bridge::start_dev(&binary, root)?;
    println!("\n==> stage explorer (Chromium): node tests/bench/explorer.mjs");
    let status = Command::new("node")
        .arg("bench/explorer.mjs")
        .current_dir(root.join("tests"))
        .env("SPECULA_URL", &bridge.url)
        .env("SPECULA_CLI", &cli)
        .env("SPECULA_CHROMIUM", tools::CHROMIUM)
        .status()
        .map_err(|e| format!("cannot run node: {e}"))?;
    drop(bridge);
    if status.success() {
        Ok(())
    } else {
        Err(format!("the browser benchmark failed with {status}"))
    }
}

/// A stage outside the test tally (benchmarks).
pub fn run_plain(root: &Path, stage: &str, program: &str, args: &[&str]) -> Result {
    println!("\n==> stage {stage}: {program} {}", args.join(" "));
    let (ok, _) = run_counted(root, program, args, &[], parse_nothing);
    if ok {
        Ok(())
    } else {
        Err(format!("stage {stage} failed"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libtest_summary_lines_are_counted() {
        let mut c = Counts::default();
        parse_libtest(
            "test result: ok. 12 passed; 0 failed; 1 ignored; 0 measured; 0 filtered out; finished in 0.01s",
            &mut c,
        );
        parse_libtest(
            "test result: FAILED. 3 passed; 2 failed; 0 ignored; 0 measured; 0 filtered out",
            &mut c,
        );
        parse_libtest("running 5 tests", &mut c);
        assert_eq!(
            c,
            Counts {
                passed: 15,
                failed: 2
            }
        );
    }

    #[test]
    fn tap_summary_lines_are_counted() {
        let mut c = Counts::default();
        for line in ["# tests 4", "# pass 3", "# fail 1", "ok 1 - page loads"] {
            parse_tap(line, &mut c);
        }
        assert_eq!(
            c,
            Counts {
                passed: 3,
                failed: 1
            }
        );
    }

    #[test]
    fn a_stage_failing_without_a_failed_test_counts_as_a_failure() {
        let mut t = Tally::default();
        t.record(
            "wasm",
            false,
            Counts {
                passed: 4,
                failed: 0,
            },
        );
        assert_eq!((t.passed, t.failed), (4, 1));
        assert_eq!(t.failed_stages, vec!["wasm".to_string()]);
    }
}

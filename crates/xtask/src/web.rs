//! Building the two deliverables the page needs: the web crate's wasm bundle
//! in `web/pkg/`, and the bridge binary that serves it.

use crate::Result;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    Debug,
    Release,
}

impl Profile {
    fn dir(self) -> &'static str {
        match self {
            Profile::Debug => "debug",
            Profile::Release => "release",
        }
    }
    fn flag(self) -> Option<&'static str> {
        (self == Profile::Release).then_some("--release")
    }
}

pub fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
}

fn cargo(root: &Path, args: &[&str]) -> Result {
    println!("xtask: cargo {}", args.join(" "));
    let status = Command::new("cargo")
        .args(args)
        .current_dir(root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("`cargo {}` failed with {status}", args.join(" ")))
    }
}

/// Compiles the web crate to wasm32 and runs `wasm-bindgen --target no-modules`,
/// writing `web/pkg/specula_web.js` and `web/pkg/specula_web_bg.wasm`. The classic-script
/// form (a global `wasm_bindgen`) loads the same way in the page, in a worker
/// (`importScripts`) and inlined in the single-file explorer.
pub fn build_pkg(root: &Path, profile: Profile) -> Result {
    let mut args = vec![
        "build",
        "-p",
        "specula-web",
        "--lib",
        "--target",
        "wasm32-unknown-unknown",
    ];
    args.extend(profile.flag());
    cargo(root, &args)?;
    let wasm = target_dir(root)
        .join("wasm32-unknown-unknown")
        .join(profile.dir())
        .join("specula_web.wasm");
    let out = root.join("web").join("pkg");
    println!("xtask: wasm-bindgen --target no-modules -> {}", out.display());
    let status = Command::new("wasm-bindgen")
        .arg("--target")
        .arg("no-modules")
        .arg("--no-typescript")
        .arg("--out-dir")
        .arg(&out)
        .arg(&wasm)
        .status()
        .map_err(|e| format!("cannot run wasm-bindgen: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("wasm-bindgen failed with {status}"))
    }
}

/// Builds `specula-bridge` and returns the path of the binary.
pub fn build_bridge(root: &Path, profile: Profile) -> Result<PathBuf> {
    let mut args = vec!["build", "-p", "specula-bridge", "--bin", "specula-bridge"];
    args.extend(profile.flag());
    cargo(root, &args)?;
    Ok(target_dir(root).join(profile.dir()).join("specula-bridge"))
}

/// Copies the page — `index.html` and [`site_files`] — into
/// `target/site/`, fresh, and returns that directory.
pub fn stage_site(root: &Path) -> Result<PathBuf> {
    let site = target_dir(root).join("site");
    if site.exists() {
        std::fs::remove_dir_all(&site).map_err(|e| format!("{}: {e}", site.display()))?;
    }
    let mut files = site_files(root)?;
    files.push(root.join("index.html"));
    for from in files {
        let rel = from.strip_prefix(root).map_err(|e| e.to_string())?;
        let to = site.join(rel);
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        std::fs::copy(&from, &to)
            .map_err(|e| format!("copy {} -> {}: {e}", from.display(), to.display()))?;
    }
    Ok(site)
}

/// Builds the release bridge with the staged `site` embedded (the
/// `embed-site` feature reads `SPECULA_SITE_DIR` at compile time).
pub fn build_embedded_bridge(root: &Path, site: &Path) -> Result<PathBuf> {
    let args = [
        "build",
        "-p",
        "specula-bridge",
        "--bin",
        "specula-bridge",
        "--release",
        "--features",
        "embed-site",
    ];
    println!(
        "xtask: SPECULA_SITE_DIR={} cargo {}",
        site.display(),
        args.join(" ")
    );
    let status = Command::new("cargo")
        .args(args)
        .env("SPECULA_SITE_DIR", site)
        .current_dir(root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !status.success() {
        return Err(format!("building the embedded bridge failed with {status}"));
    }
    Ok(target_dir(root).join("release").join("specula-bridge"))
}

/// The files of `web/` the page loads (scripts, styles, the wasm bundle):
/// everything but the crate's sources and tests.
pub fn site_files(root: &Path) -> Result<Vec<PathBuf>> {
    fn walk(dir: &Path, top: bool, out: &mut Vec<PathBuf>) -> Result {
        let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for entry in entries {
            let path = entry.map_err(|e| e.to_string())?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if path.is_dir() {
                if !(top && matches!(name, "src" | "tests")) {
                    walk(&path, false, out)?;
                }
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("js" | "css" | "wasm" | "html" | "svg")
            ) {
                out.push(path);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    walk(&root.join("web"), true, &mut files)?;
    Ok(files)
}

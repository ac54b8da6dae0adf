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
    println!(
        "xtask: wasm-bindgen --target no-modules -> {}",
        out.display()
    );
    // With its TypeScript declarations (`specula_web.d.ts`): `tsc` checks the
    // page's scripts against the Rust signatures (the `ts-check` stage).
    let status = Command::new("wasm-bindgen")
        .arg("--target")
        .arg("no-modules")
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

/// Builds the `specula` CLI and returns the path of the binary (the browser tests compare
/// the page's fits with `specula fit --json`).
pub fn build_cli(root: &Path, profile: Profile) -> Result<PathBuf> {
    let mut args = vec!["build", "-p", "specula-cli", "--bin", "specula"];
    args.extend(profile.flag());
    cargo(root, &args)?;
    Ok(target_dir(root).join(profile.dir()).join("specula"))
}

/// Builds `specula-bridge` and returns the path of the binary.
pub fn build_bridge(root: &Path, profile: Profile) -> Result<PathBuf> {
    let mut args = vec!["build", "-p", "specula-bridge", "--bin", "specula-bridge"];
    args.extend(profile.flag());
    cargo(root, &args)?;
    Ok(target_dir(root).join(profile.dir()).join("specula-bridge"))
}

/// Copies the page — `index.html` and [`site_files`] — into
/// `target/site/`, fresh, and returns that directory. The staged service
/// worker's `VERSION` becomes [`site_version`] of the staged files, so every
/// change to the page installs a new worker with a fresh cache.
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
    let sw = site.join(SERVICE_WORKER);
    let version = site_version(&site)?;
    let text = read_text(&sw)?;
    let text = set_sw_version(&text, &version)
        .ok_or_else(|| format!("{}: no `{SW_DEV_VERSION}` line to rewrite", sw.display()))?;
    std::fs::write(&sw, text).map_err(|e| format!("{}: {e}", sw.display()))?;
    println!("xtask: {} at version {version}", sw.display());
    Ok(site)
}

/// The service worker, relative to the site (the bridge serves it at `/sw.js`).
pub const SERVICE_WORKER: &str = "web/sw.js";

/// The line of `web/sw.js` that [`stage_site`] rewrites.
const SW_DEV_VERSION: &str = "const VERSION = 'dev';";

/// `sw` with its development `VERSION` line replaced by `version`, or `None`
/// unless that line occurs exactly once.
fn set_sw_version(sw: &str, version: &str) -> Option<String> {
    (sw.matches(SW_DEV_VERSION).count() == 1)
        .then(|| sw.replacen(SW_DEV_VERSION, &format!("const VERSION = '{version}';"), 1))
}

/// A content hash (64-bit FNV-1a, as 16 hex digits) of every file of the
/// staged `site` but the service worker: relative paths and bytes, in path
/// order.
pub fn site_version(site: &Path) -> Result<String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result {
        for entry in std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))? {
            let path = entry.map_err(|e| e.to_string())?.path();
            if path.is_dir() {
                walk(&path, out)?;
            } else {
                out.push(path);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    walk(site, &mut files)?;
    files.sort();
    let mut hash = Fnv1a::default();
    for file in files {
        let rel = file.strip_prefix(site).map_err(|e| e.to_string())?;
        let rel = rel.to_string_lossy().replace('\\', "/");
        if rel == SERVICE_WORKER {
            continue;
        }
        let bytes = std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))?;
        hash.write(rel.as_bytes());
        hash.write(&[0]);
        hash.write(&(bytes.len() as u64).to_le_bytes());
        hash.write(&bytes);
    }
    Ok(format!("{:016x}", hash.0))
}

/// 64-bit FNV-1a: enough to tell versions of the page apart.
struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Fnv1a {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The single-file explorer's size budget. The wasm bundle is most of it
/// (base64 adds a third); this leaves room for growth while catching an
/// accidental debug build (over 10 MB) or a duplicated bundle. 5 MiB since the
/// hemisphere view and the page's material fit (a 3.35 MB bundle, a 4.89 MB
/// file; BENCHMARKS.md, "What the bundle is made of").
pub const SINGLE_FILE_BUDGET: u64 = 5 * 1024 * 1024;

/// Writes the single-file explorer to `out` (`dist/specula-explorer.html`):
/// `index.html` with the stylesheets in `<style>`, the classic scripts inlined
/// in their order, `web/offline.js` left out (no service worker from
/// `file://`), and before the wasm-bindgen glue a script defining
/// `window.SPECULA_INLINE = {pkg, worker, wasm}`: the glue's and the worker's
/// text and the wasm bundle in base64, from which `web/app.js` starts the
/// module and makes its workers (from a Blob URL). Needs `web/pkg/` built.
/// Returns the file's size in bytes.
pub fn write_single_file(root: &Path, out: &Path) -> Result<u64> {
    let html = single_file(root)?;
    let problems = single_file_problems(&html);
    if !problems.is_empty() {
        return Err(format!(
            "the single-file explorer is not self-contained: {}",
            problems.join("; ")
        ));
    }
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    }
    std::fs::write(out, &html).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(html.len() as u64)
}

/// The glue wasm-bindgen writes, which `index.html` loads first.
const PKG_JS: &str = "web/pkg/specula_web.js";
/// Left out of the single file: it registers the service worker.
const OFFLINE_JS: &str = "web/offline.js";

/// The text of the single-file explorer (see [`write_single_file`]).
pub fn single_file(root: &Path) -> Result<String> {
    let index = read_text(&root.join("index.html"))?;
    let wasm_path = root.join("web/pkg/specula_web_bg.wasm");
    let wasm = std::fs::read(&wasm_path).map_err(|e| format!("{}: {e}", wasm_path.display()))?;
    let pkg = read_text(&root.join(PKG_JS))?;
    let worker = read_text(&root.join("web/worker.js"))?;
    let inline = format!(
        "window.SPECULA_INLINE = {{\n  pkg: {},\n  worker: {},\n  wasm: \"{}\",\n}};",
        js_string(&pkg),
        js_string(&worker),
        base64(&wasm)
    );

    let mut html = String::with_capacity(index.len() + wasm.len() * 2);
    let mut rest = index.as_str();
    while let Some(start) = rest.find('<') {
        html.push_str(&rest[..start]);
        rest = &rest[start..];
        let end = rest
            .find('>')
            .ok_or("index.html: a tag that never closes")?;
        let tag = &rest[..=end];
        let lower = tag.to_ascii_lowercase();
        rest = &rest[end + 1..];
        if lower.starts_with("<link") && attr(tag, "rel").as_deref() == Some("stylesheet") {
            let href = attr(tag, "href").ok_or_else(|| format!("index.html: {tag} has no href"))?;
            let css = read_text(&root.join(&href))?;
            if css.to_ascii_lowercase().contains("</style") {
                return Err(format!("{href} contains `</style`"));
            }
            html.push_str(&format!("<style>/* {href} */\n{css}</style>"));
        } else if lower.starts_with("<script") && attr(tag, "src").is_some() {
            let src = attr(tag, "src").unwrap_or_default();
            let close = rest
                .to_ascii_lowercase()
                .find("</script>")
                .ok_or_else(|| format!("index.html: {tag} is never closed"))?;
            rest = &rest[close + "</script>".len()..];
            if src == OFFLINE_JS {
                continue;
            }
            if src == PKG_JS {
                html.push_str(&format!("<script>\n{inline}\n</script>\n  "));
            }
            let js = read_text(&root.join(&src))?;
            html.push_str(&format!(
                "<script>// {src}\n{}\n</script>",
                script_safe(&js)
            ));
        } else {
            html.push_str(tag);
        }
    }
    html.push_str(rest);
    Ok(html)
}

/// The value of attribute `name` in an HTML start tag (quoted with `"` or `'`).
fn attr(tag: &str, name: &str) -> Option<String> {
    let lower = tag.to_ascii_lowercase();
    let mut from = 0;
    while let Some(i) = lower[from..].find(name).map(|i| i + from) {
        from = i + name.len();
        let before = lower[..i].chars().last();
        if !before.is_some_and(char::is_whitespace) {
            continue;
        }
        let after = lower[from..].trim_start();
        let Some(value) = after.strip_prefix('=') else {
            continue;
        };
        let value = value.trim_start();
        let quote = value.chars().next()?;
        if quote != '"' && quote != '\'' {
            continue;
        }
        // Offsets into `lower` are offsets into `tag` (ASCII lowering).
        let start = tag.len() - value.len() + 1;
        let len = tag[start..].find(quote)?;
        return Some(tag[start..start + len].to_string());
    }
    None
}

/// JavaScript source made safe inside `<script>…</script>`: `</script` and
/// `<!--` (which would end the element or change how the parser reads it)
/// get a backslash, which keeps their meaning in strings, templates and
/// regular expressions, the only places they can appear in working code.
fn script_safe(js: &str) -> String {
    let mut out = String::with_capacity(js.len());
    let lower = js.to_ascii_lowercase();
    let mut i = 0;
    while i < js.len() {
        if lower[i..].starts_with("</script") {
            out.push_str("<\\/");
            i += 2;
        } else if lower[i..].starts_with("<!--") {
            out.push_str("<\\!");
            i += 2;
        } else {
            let c = js[i..].chars().next().unwrap_or_default();
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// `text` as a JavaScript (and JSON) string literal that is safe inside
/// `<script>`: every `<` is `\u003c`, so no `</script` or `<!--` can occur.
fn js_string(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + text.len() / 8 + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Standard base64 with padding (RFC 4648 §4), as `atob` reads it.
fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &b)| n | u32::from(b) << (16 - 8 * i));
        let digits = chunk.len() + 1;
        for i in 0..4 {
            if i < digits {
                out.push(char::from(ALPHABET[(n >> (18 - 6 * i) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// What keeps `html` from working as one file opened from disk: a `src` or
/// `href` attribute in the markup (outside inline scripts and styles) that
/// names anything but a `data:` URL or a fragment, a module script, or an
/// unclosed inline element. Empty when it is self-contained.
pub fn single_file_problems(html: &str) -> Vec<String> {
    let mut problems = Vec::new();
    let lower = html.to_ascii_lowercase();
    let mut i = 0;
    while let Some(start) = lower[i..].find('<').map(|s| s + i) {
        let Some(end) = lower[start..].find('>').map(|e| e + start) else {
            problems.push("a tag that never closes".to_string());
            break;
        };
        let tag = &html[start..=end];
        let ltag = &lower[start..=end];
        for name in ["src", "href"] {
            if let Some(value) = attr(tag, name) {
                let v = value.trim().to_ascii_lowercase();
                if !(v.starts_with("data:") || v.starts_with('#')) {
                    problems.push(format!("{name}={value:?} in {tag}"));
                }
            }
        }
        if ltag.starts_with("<script") && attr(tag, "type").as_deref() == Some("module") {
            problems.push(format!("a module script: {tag}"));
        }
        i = end + 1;
        // Skip the contents of inline scripts and styles: text, not markup.
        for element in ["script", "style"] {
            if ltag.starts_with(&format!("<{element}"))
                && ltag[element.len() + 1..].starts_with(|c: char| c == '>' || c.is_whitespace())
            {
                let close = format!("</{element}");
                match lower[i..].find(&close) {
                    Some(c) => i += c,
                    None => problems.push(format!("<{element}> never closed")),
                }
            }
        }
    }
    problems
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (raw, encoded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), encoded, "{raw:?}");
        }
        assert_eq!(base64(&[0xff, 0xfe, 0x00]), "//4A");
    }

    #[test]
    fn js_strings_cannot_end_a_script_element() {
        let s = js_string("a\"b\\c\n</script><!-- \u{2028}\u{1}");
        assert_eq!(s, r#""a\"b\\c\n\u003c/script\u003e\u003c!-- \u2028\u0001""#);
        assert!(!s.contains('<'));
    }

    #[test]
    fn inline_scripts_get_their_closing_tags_escaped() {
        assert_eq!(
            script_safe("x = '</SCRIPT>'; y = '<!--';"),
            r"x = '<\/SCRIPT>'; y = '<\!--';"
        );
        assert_eq!(script_safe("a < b && c"), "a < b && c");
    }

    #[test]
    fn attributes_are_read_from_start_tags() {
        let tag = r#"<link rel="stylesheet" data-href="no" href='web/a.css'>"#;
        assert_eq!(attr(tag, "href").as_deref(), Some("web/a.css"));
        assert_eq!(attr(tag, "rel").as_deref(), Some("stylesheet"));
        assert_eq!(
            attr(r#"<script src="x.js">"#, "src").as_deref(),
            Some("x.js")
        );
        assert_eq!(attr("<script>", "src"), None);
    }

    #[test]
    fn only_inline_pages_pass_the_single_file_check() {
        let ok = r##"<html><head><link rel="icon" href="data:,"><style>a{}</style></head>
<body><a href="#top">top</a><script>const s = '<img src="x.png">';</script></body></html>"##;
        assert_eq!(single_file_problems(ok), Vec::<String>::new());
        for bad in [
            r#"<script src="web/app.js"></script>"#,
            r#"<link rel="stylesheet" href="web/style.css">"#,
            r#"<img src="https://cdn.example/x.png">"#,
            r#"<script type="module">import x from './x.js';</script>"#,
            "<script>never closed",
        ] {
            assert!(!single_file_problems(bad).is_empty(), "{bad}");
        }
    }

    #[test]
    fn the_service_worker_version_line_is_rewritten_once() {
        let sw = "'use strict';\nconst VERSION = 'dev';\nconst CACHE = `specula-${VERSION}`;\n";
        assert_eq!(
            set_sw_version(sw, "0123456789abcdef").unwrap(),
            "'use strict';\nconst VERSION = '0123456789abcdef';\nconst CACHE = `specula-${VERSION}`;\n"
        );
        assert_eq!(set_sw_version("const VERSION = 'x';", "v"), None);
        let real = std::fs::read_to_string(crate::repo_root().join(SERVICE_WORKER)).unwrap();
        assert!(set_sw_version(&real, "v").is_some());
    }

    #[test]
    fn the_single_file_inlines_the_page_in_order() {
        let dir = std::env::temp_dir().join(format!("specula-single-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("web/pkg")).unwrap();
        let write = |rel: &str, text: &[u8]| std::fs::write(dir.join(rel), text).unwrap();
        write(
            "index.html",
            br#"<!doctype html><html><head><link rel="icon" href="data:,">
<link rel="stylesheet" href="web/style.css"></head><body><p>hi</p>
<script src="web/pkg/specula_web.js"></script>
<script src="web/app.js"></script>
<script src="web/offline.js"></script>
</body></html>"#,
        );
        write("web/style.css", b"body{color:red}");
        write(
            "web/pkg/specula_web.js",
            b"var wasm_bindgen = 1; // </script>",
        );
        write("web/pkg/specula_web_bg.wasm", b"\0asm");
        write(
            "web/worker.js",
            b"importScripts('pkg/specula_web.js'); // </script>",
        );
        write("web/app.js", b"go();");
        write("web/offline.js", b"register();");
        let html = single_file(&dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(single_file_problems(&html), Vec::<String>::new());
        let at = |needle: &str| {
            html.find(needle)
                .unwrap_or_else(|| panic!("{needle} not in {html}"))
        };
        assert!(at("body{color:red}") < at("window.SPECULA_INLINE"));
        assert!(at("window.SPECULA_INLINE") < at("var wasm_bindgen = 1"));
        assert!(at("var wasm_bindgen = 1") < at("go();"));
        assert!(at("wasm: \"AGFzbQ==\"") > 0);
        assert!(!html.contains("register();"));
        assert!(html.contains("<p>hi</p>"));
        assert_eq!(html.to_ascii_lowercase().matches("</script").count(), 3);
    }
}

//! ARCHITECTURE.md's invariant for this crate, checked: no HTTP, no
//! WebSocket, no axum — not among its dependencies, direct or transitive
//! (as Cargo.lock resolves them), nor named in its source.

use std::collections::BTreeSet;

const FORBIDDEN: [&str; 6] = [
    "axum",
    "axum-server",
    "hyper",
    "tower-http",
    "tungstenite",
    "tokio-tungstenite",
];

/// The packages `name` depends on, transitively, from Cargo.lock (dev-dependencies
/// included: Cargo.lock does not tell them apart, so the check is stricter than needed).
fn dependencies(lock: &toml::Table, name: &str) -> BTreeSet<String> {
    let packages = lock["package"].as_array().expect("[[package]]");
    let deps_of = |n: &str| -> Vec<String> {
        packages
            .iter()
            .filter(|p| p["name"].as_str() == Some(n))
            .flat_map(|p| p.get("dependencies").and_then(|d| d.as_array()).cloned())
            .flatten()
            .filter_map(|d| {
                d.as_str()
                    .map(|s| s.split(' ').next().unwrap_or(s).to_string())
            })
            .collect()
    };
    let mut seen = BTreeSet::new();
    let mut todo = deps_of(name);
    while let Some(d) = todo.pop() {
        if seen.insert(d.clone()) {
            todo.extend(deps_of(&d));
        }
    }
    seen
}

#[test]
fn the_scan_library_knows_no_http_nor_websocket() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let lock: toml::Table = std::fs::read_to_string(format!("{root}/Cargo.lock"))
        .unwrap()
        .parse()
        .unwrap();
    let deps = dependencies(&lock, "specula-scan");
    assert!(deps.contains("specula-instrument"), "{deps:?}");
    for f in FORBIDDEN {
        assert!(!deps.contains(f), "specula-scan depends on {f}: {deps:?}");
    }
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/src");
    for entry in std::fs::read_dir(src).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        for f in ["axum::", "hyper::", "tungstenite"] {
            assert!(!text.contains(f), "{} names {f}", path.display());
        }
    }
}

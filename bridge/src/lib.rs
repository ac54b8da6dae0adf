//! The lab bridge: a small axum server on the lab PC.
//!
//! Today it serves the explorer page (`index.html` and `web/`); the WebSocket
//! relay to the serial instruments and the scan engine arrive with the
//! instrument and protocol crates (see ARCHITECTURE.md).
//!
//! Architecture invariant: the bridge is a thin shell. Physics lives in
//! `specula-brdf`, wire messages in `specula-protocol`; nothing here computes
//! a BRDF or defines a message of its own.

use axum::Router;
use std::path::PathBuf;
use tower_http::services::{ServeDir, ServeFile};
use tower_http::trace::TraceLayer;

/// Everything the router needs, fixed at start-up.
#[derive(Clone, Debug)]
pub struct Config {
    /// The directory holding `index.html` and `web/` (the repository root in
    /// development).
    pub root: PathBuf,
}

impl Config {
    /// Checks that `root` holds the page, so a wrong `--root` fails at start
    /// with a clear message instead of serving 404s.
    pub fn new(root: impl Into<PathBuf>) -> anyhow::Result<Config> {
        let root = root.into();
        let index = root.join("index.html");
        if !index.is_file() {
            anyhow::bail!(
                "{}: no index.html here; pass --root with the directory that holds index.html and web/",
                root.display()
            );
        }
        Ok(Config { root })
    }

    fn index(&self) -> PathBuf {
        self.root.join("index.html")
    }

    fn web_dir(&self) -> PathBuf {
        self.root.join("web")
    }
}

/// The HTTP application: the page at `/`, its assets under `/web/`.
pub fn app(config: &Config) -> Router {
    Router::new()
        .route_service("/", ServeFile::new(config.index()))
        .route_service("/index.html", ServeFile::new(config.index()))
        .nest_service("/web", ServeDir::new(config.web_dir()))
        .layer(TraceLayer::new_for_http())
}

/// The URL a browser on this machine should open for a bound address.
pub fn page_url(addr: std::net::SocketAddr) -> String {
    let host = if addr.ip().is_unspecified() {
        "127.0.0.1".to_string()
    } else {
        match addr {
            std::net::SocketAddr::V4(a) => a.ip().to_string(),
            std::net::SocketAddr::V6(a) => format!("[{}]", a.ip()),
        }
    };
    format!("http://{host}:{}/", addr.port())
}

//! Serving the page: from a directory (development: the repository root),
//! or from the copy embedded in the binary (`cargo xtask dist`: the
//! `embed-site` feature with `SPECULA_SITE_DIR` set at build time), so a lab
//! PC needs one file. Either way only `/`, `/index.html`, `/sw.js` and
//! `/web/…` exist.
//!
//! `/sw.js` is `web/sw.js`, the page's service worker (offline use), served
//! at the root because a worker's scope cannot reach above the directory its
//! script is served from: from `/web/sw.js` it could not control `/`.

use crate::AppState;
use crate::config::Site;
use axum::Router;
use std::sync::Arc;
use tower_http::services::{ServeDir, ServeFile};

/// Whether this binary carries the page.
pub const EMBEDDED: bool = cfg!(feature = "embed-site");

/// The service worker's file in the site, served at `/sw.js`.
pub const SERVICE_WORKER: &str = "web/sw.js";

/// The page's routes for `site`.
pub fn routes(site: &Site) -> Router<Arc<AppState>> {
    match site {
        Site::Dir(root) => {
            let index = root.join("index.html");
            Router::new()
                .route_service("/", ServeFile::new(&index))
                .route_service("/index.html", ServeFile::new(&index))
                .route_service("/sw.js", ServeFile::new(root.join(SERVICE_WORKER)))
                .nest_service("/web", ServeDir::new(root.join("web")))
        }
        Site::Embedded => embedded::routes(),
    }
}

#[cfg(feature = "embed-site")]
mod embedded {
    use crate::AppState;
    use axum::Router;
    use axum::extract::Path;
    use axum::http::{StatusCode, header};
    use axum::response::{IntoResponse, Response};
    use axum::routing::get;
    use std::sync::Arc;

    /// The staged site: `index.html` and `web/…` (scripts, styles, the wasm
    /// bundle), as `cargo xtask dist` lays it out.
    #[derive(rust_embed::RustEmbed)]
    #[folder = "$SPECULA_SITE_DIR"]
    struct Files;

    fn file(path: &str) -> Response {
        match Files::get(path) {
            Some(f) => (
                [(header::CONTENT_TYPE, f.metadata.mimetype().to_string())],
                f.data.into_owned(),
            )
                .into_response(),
            None => StatusCode::NOT_FOUND.into_response(),
        }
    }

    pub fn routes() -> Router<Arc<AppState>> {
        Router::new()
            .route("/", get(|| async { file("index.html") }))
            .route("/index.html", get(|| async { file("index.html") }))
            .route("/sw.js", get(|| async { file(super::SERVICE_WORKER) }))
            .route(
                "/web/{*path}",
                get(|Path(path): Path<String>| async move { file(&format!("web/{path}")) }),
            )
    }
}

#[cfg(not(feature = "embed-site"))]
mod embedded {
    use crate::AppState;
    use axum::Router;
    use std::sync::Arc;

    /// Unreachable in practice: `Config::embedded` refuses to build a
    /// configuration when nothing is embedded.
    pub fn routes() -> Router<Arc<AppState>> {
        Router::new()
    }
}

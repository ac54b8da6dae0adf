//! The lab bridge: a small axum server on the lab PC.
//!
//! It serves the explorer page (`index.html` and `web/`, from disk or
//! embedded in the binary — [`site`]), speaks
//! the `specula-protocol` messages over the WebSocket `GET /ws`, and hands
//! the instrument and scan commands to `specula-scan`'s engine, which drives
//! the instrument and owns the running scan (the browser only watches and
//! commands it). Scans live under the data directory and export at
//! `GET /scans/<id>/export.csv` and `.json`.
//!
//! Modules: [`config`] (settings), [`ws`] (one task per connection: roles,
//! rate limits, dispatch), [`hub`] (event broadcast and resync), [`control`]
//! (who controls), [`site`] (the page), [`sim`] (the simulator's fault
//! control, with `--simulate` only). Sockets, timeouts, TLS and the
//! Host/Origin guard are `specula-serve`'s.
//!
//! Architecture invariant: the bridge is a thin shell. Scans, their files
//! and the instrument are `specula-scan`'s, physics `specula-brdf`'s, wire
//! messages `specula-protocol`'s; nothing here computes a BRDF, touches a
//! scan file or defines a message of its own.

pub mod config;
pub mod control;
pub mod hub;
pub mod sim;
pub mod site;
pub mod ws;

pub use config::Config;

use axum::Router;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use specula_protocol::ErrorCode;
use specula_scan::{DeviceSlot, Opened};
use specula_serve::{Guard, token_matches};
use std::sync::Arc;
use tower_http::trace::TraceLayer;

/// The one state struct every handler shares.
#[derive(Debug)]
pub struct AppState {
    pub config: Config,
    pub hub: hub::Hub,
    pub control: control::Control,
    pub device: Arc<DeviceSlot>,
    pub engine: Arc<specula_scan::Engine>,
    /// The in-process simulator (`--simulate`), whose faults `/sim/fault`
    /// sets; `None` with a real instrument.
    pub sim: Option<specula_instrument::SimHandle>,
}

impl AppState {
    /// Loads the stored scans (marking open ones interrupted) and wraps the
    /// instrument, if any.
    pub fn new(config: Config, device: Option<Opened>) -> anyhow::Result<Arc<AppState>> {
        AppState::with_sim(config, device, None)
    }

    /// As [`AppState::new`], with the simulator that `device` talks to (its
    /// fault control is then served at `/sim/fault`).
    pub fn with_sim(
        config: Config,
        device: Option<Opened>,
        sim: Option<specula_instrument::SimHandle>,
    ) -> anyhow::Result<Arc<AppState>> {
        let hub = hub::Hub::new(config.event_capacity);
        let device = DeviceSlot::new(device);
        let events = Arc::new(hub.clone());
        let engine = specula_scan::Engine::open(config.data_dir.clone(), events, device.clone())
            .map_err(|e| anyhow::anyhow!("data directory {}: {e}", config.data_dir.display()))?;
        Ok(Arc::new(AppState {
            config,
            hub,
            control: control::Control::default(),
            device,
            engine,
            sim,
        }))
    }
}

/// The HTTP application: the page at `/`, its assets under `/web/`, the
/// WebSocket at `/ws`, exports under `/scans/`, and with the simulator its
/// fault control at `/sim/fault`; all behind the Host/Origin guard.
pub fn router(state: Arc<AppState>) -> Router {
    let c = &state.config;
    let guard = Arc::new(Guard::new(
        c.listen,
        c.tls,
        &c.allow_hosts,
        &c.allow_origins,
    ));
    let mut routes = site::routes(&state.config.site)
        .route("/ws", get(ws::handler))
        .route("/scans/{id}/{file}", get(export));
    if state.sim.is_some() {
        routes = routes.route("/sim/fault", get(sim::get_fault).post(sim::set_fault));
    }
    routes
        .with_state(state)
        .layer(axum::middleware::from_fn_with_state(
            guard,
            specula_serve::guard::guard,
        ))
        .layer(TraceLayer::new_for_http())
}

/// The application without an instrument (the page, stored scans).
pub fn app(config: &Config) -> anyhow::Result<Router> {
    Ok(router(AppState::new(config.clone(), None)?))
}

/// The URL a browser on this machine should open for a bound address
/// (`https://` when the page is served over TLS).
pub fn page_url(addr: std::net::SocketAddr, tls: bool) -> String {
    let host = if addr.ip().is_unspecified() {
        "127.0.0.1".to_string()
    } else {
        match addr {
            std::net::SocketAddr::V4(a) => a.ip().to_string(),
            std::net::SocketAddr::V6(a) => format!("[{}]", a.ip()),
        }
    };
    let scheme = if tls { "https" } else { "http" };
    format!("{scheme}://{host}:{}/", addr.port())
}

/// The start URL with the token, Jupyter style: `http://127.0.0.1:8080/?token=…`.
pub fn start_url(addr: std::net::SocketAddr, tls: bool, token: &str) -> String {
    format!("{}?token={token}", page_url(addr, tls))
}

fn query_token(uri: &Uri) -> Option<&str> {
    uri.query()?
        .split('&')
        .find_map(|kv| kv.strip_prefix("token="))
}

/// The token an HTTP request carries, as `?token=` or `Authorization: Bearer`.
pub(crate) fn given_token<'a>(headers: &'a HeaderMap, uri: &'a Uri) -> &'a str {
    // RFC 7235: the scheme name is case-insensitive (`bearer`, `BEARER`).
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, token)| token.trim());
    query_token(uri).or(bearer).unwrap_or("")
}

/// True when an HTTP request carries the start-up token, as `?token=` or
/// `Authorization: Bearer`.
pub(crate) fn has_token(state: &AppState, headers: &HeaderMap, uri: &Uri) -> bool {
    token_matches(&state.config.token, given_token(headers, uri))
}

/// True when an HTTP request carries the start-up token or the read-only
/// viewer token (what reading the scans needs).
pub(crate) fn has_view_token(state: &AppState, headers: &HeaderMap, uri: &Uri) -> bool {
    let given = given_token(headers, uri);
    token_matches(&state.config.token, given) || token_matches(&state.config.viewer_token, given)
}

/// `GET /scans/<id>/export.csv` and `/export.json`: the scan's points in
/// the explorer's formats. Needs the token or the viewer token (`?token=`
/// or `Authorization: Bearer`) unless anonymous viewers are allowed.
async fn export(
    State(state): State<Arc<AppState>>,
    Path((id, file)): Path<(String, String)>,
    headers: HeaderMap,
    uri: Uri,
) -> Response {
    if !state.config.allow_anonymous_viewers && !has_view_token(&state, &headers, &uri) {
        return (
            StatusCode::UNAUTHORIZED,
            "export needs ?token= from the bridge's start URL\n",
        )
            .into_response();
    }
    let (format, mime, ext) = match file.as_str() {
        "export.csv" => (
            specula_scan::export::ExportFormat::Csv,
            "text/csv; charset=utf-8",
            "csv",
        ),
        "export.json" => (
            specula_scan::export::ExportFormat::Json,
            "application/json",
            "json",
        ),
        _ => {
            return (
                StatusCode::NOT_FOUND,
                "no such export; try export.csv or export.json\n",
            )
                .into_response();
        }
    };
    match state.engine.export(&id, format).await {
        Ok(bytes) => {
            let mut r = bytes.into_response();
            r.headers_mut()
                .insert(header::CONTENT_TYPE, HeaderValue::from_static(mime));
            if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{id}.{ext}\"")) {
                r.headers_mut().insert(header::CONTENT_DISPOSITION, v);
            }
            r
        }
        Err(e) if e.code == ErrorCode::NotFound => {
            (StatusCode::NOT_FOUND, format!("no scan {id:?}\n")).into_response()
        }
        Err(e) => (
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("export of {id}: {}\n", e.message),
        )
            .into_response(),
    }
}

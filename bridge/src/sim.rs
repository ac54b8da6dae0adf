//! The simulator's fault control, served only by a `--simulate` bridge (a
//! bridge on a real instrument has no such route): `POST /sim/fault` with a
//! fault in the simulator's own syntax as the body ([`Fault::parse`]:
//! `ERROR -240`, `STALL 2 COUNT 3`, `GARBLE`, `SLOW 0.5`, `DISCONNECT [s]`,
//! `NONE`) injects it into the running simulator, as a faulty instrument would
//! fail, for demos and the browser tests; `GET /sim/fault` says which fault is
//! in force. Both need the start-up token (`?token=` or
//! `Authorization: Bearer`), anonymous viewers or not.
//!
//! This is plain HTTP beside the page, not a protocol message: the page never
//! sends it, and every fault still reaches the bridge through the serial
//! driver.

use crate::{AppState, has_token};
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use specula_instrument::{Fault, SimHandle};
use std::sync::Arc;

/// The longest body accepted (a fault is a few words).
const MAX_BODY: usize = 256;

/// The simulator, if the request may use it.
fn authorized<'a>(
    state: &'a AppState,
    headers: &HeaderMap,
    uri: &Uri,
) -> Result<&'a SimHandle, Response> {
    if !has_token(state, headers, uri) {
        return Err((
            StatusCode::UNAUTHORIZED,
            "sim/fault needs ?token= (or Authorization: Bearer) from the bridge's start URL\n",
        )
            .into_response());
    }
    state.sim.as_ref().ok_or_else(|| {
        (
            StatusCode::NOT_FOUND,
            "sim/fault: this bridge runs no simulator (start it with --simulate)\n",
        )
            .into_response()
    })
}

fn in_force(sim: &SimHandle) -> Response {
    format!("{}\n", sim.fault()).into_response()
}

/// `GET /sim/fault`: the fault in force (`NONE` when there is none).
pub async fn get_fault(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    uri: Uri,
) -> Response {
    match authorized(&state, &headers, &uri) {
        Ok(sim) => in_force(sim),
        Err(r) => r,
    }
}

/// `POST /sim/fault`: injects the fault in the body (`NONE` clears it);
/// answers with the fault now in force, or 400 and why the body is not one.
pub async fn set_fault(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    uri: Uri,
    body: String,
) -> Response {
    let sim = match authorized(&state, &headers, &uri) {
        Ok(sim) => sim,
        Err(r) => return r,
    };
    if body.len() > MAX_BODY {
        return (
            StatusCode::PAYLOAD_TOO_LARGE,
            format!(
                "sim/fault: a fault is a few words, not {} bytes\n",
                body.len()
            ),
        )
            .into_response();
    }
    let (fault, count) = match Fault::parse(&body) {
        Ok(f) => f,
        Err(e) => {
            return (
                StatusCode::BAD_REQUEST,
                format!(
                    "sim/fault: {e}; send e.g. ERROR -240, STALL 2 COUNT 3, GARBLE, SLOW 0.5, DISCONNECT 5 or NONE\n"
                ),
            )
                .into_response();
        }
    };
    match count {
        Some(n) => sim.set_fault_times(fault, n),
        None => sim.set_fault(fault),
    }
    tracing::warn!(%fault, count, "simulator fault set over HTTP");
    in_force(sim)
}

//! `/sim/fault`: a `--simulate` bridge's fault control. It needs the token,
//! refuses what is not a fault with a clear message, and the fault it sets
//! reaches the bridge through the serial driver like a real device's would.
//! A bridge without the simulator has no such route.

mod common;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode};
use common::*;
use http_body_util::BodyExt;
use specula_bridge::{AppState, Config};
use specula_instrument::Sample;
use specula_protocol::Axis;
use std::sync::Arc;
use tower::ServiceExt;

async fn simulated() -> (Arc<AppState>, tempfile::TempDir) {
    let (sim, dev) = simulated_instrument(Sample::S3, 1000.0).await;
    let data = tempfile::tempdir().unwrap();
    let mut config = Config::new(repo_root()).unwrap();
    config.data_dir = data.path().join("scans");
    config.token = TOKEN.into();
    let state = AppState::with_sim(config, Some(dev), Some(sim)).unwrap();
    (state, data)
}

async fn call(
    state: &Arc<AppState>,
    method: Method,
    uri: &str,
    bearer: Option<&str>,
    body: &str,
) -> (StatusCode, String) {
    let mut req = Request::builder()
        .method(method)
        .uri(uri)
        .header("host", "127.0.0.1:8080");
    if let Some(t) = bearer {
        req = req.header("authorization", format!("Bearer {t}"));
    }
    let response = specula_bridge::router(state.clone())
        .oneshot(req.body(Body::from(body.to_string())).unwrap())
        .await
        .unwrap();
    let status = response.status();
    let bytes = response.into_body().collect().await.unwrap().to_bytes();
    (status, String::from_utf8_lossy(&bytes).into_owned())
}

async fn move_theta_r(state: &AppState, deg: f64) -> Result<(), String> {
    let mut d = state.device.lock().await.map_err(|e| e.to_string())?;
    d.move_axis(Axis::ThetaR, deg)
        .await
        .map_err(|e| e.to_string())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fault_control_needs_the_token() {
    let (state, _data) = simulated().await;
    for bearer in [None, Some("wrong-token-0123456789")] {
        let (status, body) = call(&state, Method::POST, "/sim/fault", bearer, "ERROR -240").await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{body}");
        assert!(body.contains("needs ?token="), "{body}");
        let (status, _) = call(&state, Method::GET, "/sim/fault", bearer, "").await;
        assert_eq!(status, StatusCode::UNAUTHORIZED);
    }
    assert_eq!(
        state.sim.as_ref().unwrap().fault(),
        specula_instrument::Fault::None
    );
    // The token in the query works too.
    let uri = format!("/sim/fault?token={TOKEN}");
    let (status, body) = call(&state, Method::GET, &uri, None, "").await;
    assert_eq!((status, body.as_str()), (StatusCode::OK, "NONE\n"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn what_is_not_a_fault_is_refused_with_the_reason() {
    let (state, _data) = simulated().await;
    let long = "STALL ".repeat(100);
    for (bad, why) in [
        ("", "missing fault kind"),
        ("BOOM", "unknown fault BOOM"),
        ("STALL x", "STALL needs a duration"),
        ("ERROR 0", "nonzero integer code"),
        ("GARBLE COUNT 0", "COUNT needs a whole number"),
    ] {
        let (status, body) = call(&state, Method::POST, "/sim/fault", Some(TOKEN), bad).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad:?}: {body}");
        assert!(body.starts_with("sim/fault: "), "{body}");
        assert!(body.contains(why), "{bad:?}: {body}");
        assert!(body.contains("send e.g. ERROR -240"), "{body}");
    }
    let (status, body) = call(&state, Method::POST, "/sim/fault", Some(TOKEN), &long).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    let (_, body) = call(&state, Method::GET, "/sim/fault", Some(TOKEN), "").await;
    assert_eq!(body, "NONE\n", "nothing was injected");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_injected_fault_reaches_the_bridge_through_the_driver_until_cleared() {
    let (state, _data) = simulated().await;
    move_theta_r(&state, 5.0).await.unwrap();
    let (status, body) = call(
        &state,
        Method::POST,
        "/sim/fault",
        Some(TOKEN),
        "error -240",
    )
    .await;
    assert_eq!((status, body.as_str()), (StatusCode::OK, "ERROR -240\n"));
    let (_, body) = call(&state, Method::GET, "/sim/fault", Some(TOKEN), "").await;
    assert_eq!(body, "ERROR -240\n");
    let e = move_theta_r(&state, 10.0).await.unwrap_err();
    assert!(e.contains("device error -240: Hardware error"), "{e}");
    // Until cleared: the next command fails the same way.
    let e = move_theta_r(&state, 10.0).await.unwrap_err();
    assert!(e.contains("device error -240"), "{e}");
    let (status, body) = call(&state, Method::POST, "/sim/fault", Some(TOKEN), "NONE").await;
    assert_eq!((status, body.as_str()), (StatusCode::OK, "NONE\n"));
    move_theta_r(&state, 10.0).await.unwrap();
    // With COUNT the fault clears itself after that many commands.
    let (status, _) = call(
        &state,
        Method::POST,
        "/sim/fault",
        Some(TOKEN),
        "ERROR -240 COUNT 1",
    )
    .await;
    assert_eq!(status, StatusCode::OK);
    assert!(move_theta_r(&state, 12.0).await.is_err());
    move_theta_r(&state, 12.0).await.unwrap();
}

#[tokio::test]
async fn a_bridge_without_the_simulator_has_no_fault_control() {
    let data = tempfile::tempdir().unwrap();
    let mut config = Config::new(repo_root()).unwrap();
    config.data_dir = data.path().join("scans");
    config.token = TOKEN.into();
    let state = AppState::new(config, None).unwrap();
    for method in [Method::GET, Method::POST] {
        let (status, _) = call(&state, method, "/sim/fault", Some(TOKEN), "ERROR -240").await;
        assert_eq!(status, StatusCode::NOT_FOUND);
    }
}

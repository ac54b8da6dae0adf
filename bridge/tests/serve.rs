//! The bridge serves the page and its assets from the repository, and nothing
//! else of it.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use std::path::PathBuf;
use tower::ServiceExt;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

async fn get(path: &str) -> (StatusCode, String, String) {
    get_with_host(path, "127.0.0.1:8080").await
}

async fn get_with_host(path: &str, host: &str) -> (StatusCode, String, String) {
    let data = tempfile::tempdir().unwrap();
    let mut config = specula_bridge::Config::new(repo_root()).unwrap();
    config.data_dir = data.path().to_path_buf();
    let response = specula_bridge::app(&config)
        .unwrap()
        .oneshot(
            Request::get(path)
                .header("host", host)
                .body(Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    let status = response.status();
    let content_type = response
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let body = response.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        content_type,
        String::from_utf8_lossy(&body).into_owned(),
    )
}

#[tokio::test]
async fn root_serves_the_page() {
    let (status, content_type, body) = get("/").await;
    assert_eq!(status, StatusCode::OK);
    assert!(content_type.starts_with("text/html"), "{content_type}");
    assert_eq!(
        body,
        std::fs::read_to_string(repo_root().join("index.html")).unwrap()
    );
}

#[tokio::test]
async fn web_assets_are_served_with_their_types() {
    let (status, content_type, body) = get("/web/app.js").await;
    assert_eq!(status, StatusCode::OK);
    assert!(content_type.contains("javascript"), "{content_type}");
    assert_eq!(
        body,
        std::fs::read_to_string(repo_root().join("web/app.js")).unwrap()
    );
    let (status, content_type, _) = get("/web/style.css").await;
    assert_eq!(status, StatusCode::OK);
    assert!(content_type.starts_with("text/css"), "{content_type}");
}

#[tokio::test]
async fn the_service_worker_is_served_at_the_root_to_control_the_whole_page() {
    let (status, content_type, body) = get("/sw.js").await;
    assert_eq!(status, StatusCode::OK);
    assert!(content_type.contains("javascript"), "{content_type}");
    assert_eq!(
        body,
        std::fs::read_to_string(repo_root().join("web/sw.js")).unwrap()
    );
}

#[tokio::test]
async fn files_outside_the_page_are_not_served() {
    for path in [
        "/Cargo.toml",
        "/web/../Cargo.toml",
        "/web/%2e%2e/Cargo.toml",
        "/.git/config",
    ] {
        let (status, _, _) = get(path).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{path}");
    }
}

#[test]
fn a_root_without_the_page_is_refused_at_start() {
    let err = specula_bridge::Config::new(repo_root().join("bridge")).unwrap_err();
    assert!(err.to_string().contains("no index.html"), "{err}");
}

#[tokio::test]
async fn a_foreign_host_is_refused_even_for_the_page() {
    for host in ["evil.example:8080", "127.0.0.1:9999", "localhost"] {
        let (status, _, body) = get_with_host("/", host).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "{host}");
        assert!(body.contains("DNS rebinding"), "{body}");
    }
    let (status, _, _) = get_with_host("/", "localhost:8080").await;
    assert_eq!(status, StatusCode::OK);
}

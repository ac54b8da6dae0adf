//! Issue #16, item 6: TLS for LAN mode. The real binary serves HTTPS and
//! WSS with a self-signed certificate it generates once and keeps, or with
//! the lab's own; the fingerprint it prints is the SHA-256 of the
//! certificate a client receives; LAN mode is TLS unless `--no-tls`, which
//! says at start what it exposes.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, ServerName};
use specula_protocol::*;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_rustls::client::TlsStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// A TLS client that trusts exactly the certificates in `pem`.
fn client(pem: &[u8]) -> tokio_rustls::TlsConnector {
    let mut roots = rustls::RootCertStore::empty();
    for cert in CertificateDer::pem_slice_iter(pem) {
        roots.add(cert.unwrap()).unwrap();
    }
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    tokio_rustls::TlsConnector::from(Arc::new(config))
}

async fn tls_connect(addr: SocketAddr, pem: &[u8], name: &str) -> TlsStream<tokio::net::TcpStream> {
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let name = ServerName::try_from(name.to_string()).unwrap();
    client(pem).connect(name, tcp).await.unwrap()
}

/// SHA-256 of `der` as `AB:CD:…`, computed here.
fn sha256_hex(der: &[u8]) -> String {
    let d = ring::digest::digest(&ring::digest::SHA256, der);
    let hex: Vec<String> = d.as_ref().iter().map(|b| format!("{b:02X}")).collect();
    hex.join(":")
}

/// The certificate the server presented on `s`.
fn served_cert(s: &TlsStream<tokio::net::TcpStream>) -> Vec<u8> {
    s.get_ref().1.peer_certificates().unwrap()[0].to_vec()
}

async fn https_get_status(s: TlsStream<tokio::net::TcpStream>, addr: SocketAddr) -> u16 {
    http_status(s, "/", &[format!("Host: {addr}")]).await
}

/// A WSS upgrade with this `Origin`, then `hello{token}`: the reply, or
/// the HTTP status of a refused upgrade.
async fn wss_hello(addr: SocketAddr, pem: &[u8], origin: &str) -> Result<ServerMessage, u16> {
    let s = tls_connect(addr, pem, "127.0.0.1").await;
    let mut req = format!("wss://{addr}/ws").into_client_request().unwrap();
    req.headers_mut().insert("Origin", origin.parse().unwrap());
    let (mut ws, _) = match tokio_tungstenite::client_async(req, s).await {
        Ok(ok) => ok,
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => return Err(r.status().as_u16()),
        Err(e) => panic!("wss: {e}"),
    };
    let hello = serde_json::to_string(&Request::new(
        1,
        Command::Hello {
            token: Some(TOKEN.into()),
        },
    ))
    .unwrap();
    ws.send(Message::text(hello)).await.unwrap();
    loop {
        let m = tokio::time::timeout(WAIT, ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let m: ServerMessage = serde_json::from_str(t.as_str()).unwrap();
            if matches!(m, ServerMessage::Reply { .. }) {
                return Ok(m);
            }
        }
    }
}

fn is_operator_welcome(m: &ServerMessage) -> bool {
    matches!(
        m,
        ServerMessage::Reply {
            outcome: Outcome::Ok(Reply::Welcome {
                role: Role::Operator,
                ..
            }),
            ..
        }
    )
}

#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_self_signed_certificate_is_generated_once_kept_and_its_fingerprint_printed() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("scans");
    let bridge = spawn_bridge_with(&data, &["--tls"], "info");
    let addr = bridge.addr;
    assert!(
        bridge
            .start_url
            .starts_with(&format!("https://{addr}/?token=")),
        "{}",
        bridge.start_url
    );
    let printed = bridge
        .fingerprint
        .clone()
        .expect("a fingerprint beside the URL");
    let pem = std::fs::read(data.join("tls/cert.pem")).unwrap();
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&data.join("tls/key.pem")), 0o600);

    // What a client receives is what was printed.
    let s = tls_connect(addr, &pem, "127.0.0.1").await;
    assert_eq!(sha256_hex(&served_cert(&s)), printed);
    assert_eq!(https_get_status(s, addr).await, 200);
    // WSS from the bridge's own https:// page; a plain-http Origin is not it.
    let welcome = wss_hello(addr, &pem, &format!("https://{addr}"))
        .await
        .unwrap();
    assert!(is_operator_welcome(&welcome), "{welcome:?}");
    assert_eq!(
        wss_hello(addr, &pem, &format!("http://{addr}"))
            .await
            .unwrap_err(),
        403
    );
    // Plain HTTP on the TLS port gets no page.
    let mut plain = tokio::net::TcpStream::connect(addr).await.unwrap();
    plain
        .write_all(
            format!("GET / HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
        )
        .await
        .unwrap();
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(15), plain.read_to_end(&mut buf)).await;
    assert!(!String::from_utf8_lossy(&buf).contains("200 OK"));
    // The certificate's directory is not taken for a scan.
    let mut op = WssClient::open(addr, &pem).await;
    match op.ok(Command::ListScans).await {
        Reply::Scans { scans } => assert!(scans.is_empty(), "{scans:?}"),
        r => panic!("{r:?}"),
    }
    assert!(bridge.log_lines("skipping").is_empty());
    assert_eq!(bridge.log_lines("generated now").len(), 1);
    drop(bridge);

    // Restarted: the same certificate, not a new one.
    let again = spawn_bridge_with(&data, &["--tls"], "info");
    assert_eq!(again.fingerprint.as_deref(), Some(printed.as_str()));
    let s = tls_connect(again.addr, &pem, "localhost").await;
    assert_eq!(sha256_hex(&served_cert(&s)), printed);
    assert!(again.log_lines("generated now").is_empty());
}

/// A minimal WSS client (hello with the token, then requests).
struct WssClient {
    ws: tokio_tungstenite::WebSocketStream<TlsStream<tokio::net::TcpStream>>,
    next_id: u64,
}

impl WssClient {
    async fn open(addr: SocketAddr, pem: &[u8]) -> WssClient {
        let s = tls_connect(addr, pem, "127.0.0.1").await;
        let req = format!("wss://{addr}/ws").into_client_request().unwrap();
        let (ws, _) = tokio_tungstenite::client_async(req, s).await.unwrap();
        let mut c = WssClient { ws, next_id: 1 };
        let _ = c
            .ok(Command::Hello {
                token: Some(TOKEN.into()),
            })
            .await;
        c
    }

    async fn ok(&mut self, command: Command) -> Reply {
        let id = self.next_id;
        self.next_id += 1;
        let text = serde_json::to_string(&Request::new(id, command)).unwrap();
        self.ws.send(Message::text(text)).await.unwrap();
        loop {
            let m = tokio::time::timeout(WAIT, self.ws.next())
                .await
                .unwrap()
                .unwrap()
                .unwrap();
            if let Message::Text(t) = m {
                if let ServerMessage::Reply { outcome, .. } =
                    serde_json::from_str(t.as_str()).unwrap()
                {
                    match outcome {
                        Outcome::Ok(r) => return r,
                        Outcome::Error(e) => panic!("{e}"),
                    }
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_labs_own_certificate_is_served() {
    let tmp = tempfile::tempdir().unwrap();
    let own = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let (cert, key) = (tmp.path().join("lab.crt"), tmp.path().join("lab.key"));
    std::fs::write(&cert, own.cert.pem()).unwrap();
    std::fs::write(&key, own.signing_key.serialize_pem()).unwrap();
    let bridge = spawn_bridge_with(
        &tmp.path().join("scans"),
        &[
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ],
        "info",
    );
    let s = tls_connect(bridge.addr, own.cert.pem().as_bytes(), "localhost").await;
    assert_eq!(served_cert(&s), own.cert.der().to_vec());
    assert_eq!(
        bridge.fingerprint.as_deref(),
        Some(sha256_hex(own.cert.der()).as_str())
    );
    assert_eq!(https_get_status(s, bridge.addr).await, 200);
    assert!(
        !tmp.path().join("scans/tls").exists(),
        "no self-signed one is made"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lan_mode_is_tls_by_default_and_plain_http_says_what_it_exposes() {
    let tmp = tempfile::tempdir().unwrap();
    let lan = spawn_bridge_with(&tmp.path().join("a"), &["--listen", "0.0.0.0"], "warn");
    assert!(lan.start_url.starts_with("https://"), "{}", lan.start_url);
    let pem = std::fs::read(tmp.path().join("a/tls/cert.pem")).unwrap();
    let s = tls_connect(lan.addr, &pem, "127.0.0.1").await;
    assert_eq!(https_get_status(s, lan.addr).await, 200);
    assert!(lan.log_lines("in clear").is_empty());

    let plain = spawn_bridge_with(
        &tmp.path().join("b"),
        &["--listen", "0.0.0.0", "--no-tls"],
        "warn",
    );
    assert!(
        plain.start_url.starts_with("http://"),
        "{}",
        plain.start_url
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while plain.log_lines("in clear").is_empty() && std::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let warned = plain.log_lines("in clear");
    assert_eq!(warned.len(), 1, "{warned:?}");
    assert!(warned[0].contains("the token"), "{warned:?}");
    // Loopback stays plain HTTP without a word.
    let local = spawn_bridge_with(&tmp.path().join("c"), &[], "warn");
    assert!(local.start_url.starts_with("http://127.0.0.1:"));
    assert!(local.log_lines("in clear").is_empty());
}

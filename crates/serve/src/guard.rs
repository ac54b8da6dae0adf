//! The three locks of a page served to a lab: `Host` (DNS rebinding),
//! `Origin` on WebSocket upgrades (cross-site WebSocket hijacking) and the
//! start-up token (control).
//!
//! - Every HTTP request whose `Host` is not a loopback name with the server's
//!   port (`localhost`, `127.0.0.1`, `[::1]`), the configured listen address,
//!   or an `--allow-host` value gets 403. A page on an attacker's domain that
//!   rebinds its name to 127.0.0.1 sends its own name as `Host` and is refused
//!   (cf. Vite CVE-2025-24010).
//! - A WebSocket upgrade whose `Origin` is neither the server's own
//!   (`http://` or, over TLS, `https://` + the accepted `Host`, or a loopback name with the port) nor an
//!   `--allow-origin` value gets 403. Requests without `Origin` (not from a
//!   browser) pass; they still need the token to control anything.
//! - The token: ≥128 bits from the OS RNG, printed in the start URL; compared
//!   in constant time. What a token unlocks is the application's.

use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;

/// A fresh random token: 24 bytes (192 bits) from the OS RNG, as hex.
pub fn random_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 24];
    getrandom::fill(&mut bytes)
        .map_err(|e| anyhow::anyhow!("no OS randomness for the token: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Compares two secrets without an early exit on the first difference.
pub fn token_matches(expected: &str, given: &str) -> bool {
    let (a, b) = (expected.as_bytes(), given.as_bytes());
    let mut diff = a.len() ^ b.len();
    for (i, x) in a.iter().enumerate() {
        diff |= usize::from(x ^ b.get(i).copied().unwrap_or(0));
    }
    diff == 0 && !a.is_empty()
}

/// The accepted `Host` and `Origin` values, computed once.
#[derive(Debug)]
pub struct Guard {
    hosts: Vec<String>,
    origins: Vec<String>,
    /// `https` when the page is served over TLS, else `http`.
    scheme: &'static str,
}

fn normalize(s: &str) -> String {
    s.trim().trim_end_matches('/').to_ascii_lowercase()
}

impl Guard {
    /// The lists for a server bound to `listen` (its port is the one
    /// accepted), serving over TLS or not, with the extra `Host` values
    /// (`--allow-host`) and page origins (`--allow-origin`) allowed.
    pub fn new(
        listen: SocketAddr,
        tls: bool,
        allow_hosts: &[String],
        allow_origins: &[String],
    ) -> Guard {
        let port = listen.port();
        let mut names = vec![
            "localhost".to_string(),
            "127.0.0.1".to_string(),
            "[::1]".to_string(),
        ];
        let ip = listen.ip();
        if !ip.is_unspecified() {
            names.push(match ip {
                IpAddr::V4(a) => a.to_string(),
                IpAddr::V6(a) => format!("[{a}]"),
            });
        }
        let mut hosts: Vec<String> = Vec::new();
        for n in &names {
            hosts.push(format!("{n}:{port}"));
            if port == 80 {
                hosts.push(n.clone());
            }
        }
        for h in allow_hosts {
            let h = normalize(h);
            if !h.contains(':') || h.ends_with(']') {
                hosts.push(format!("{h}:{port}"));
            }
            hosts.push(h);
        }
        let scheme = if tls { "https" } else { "http" };
        let mut origins: Vec<String> = names
            .iter()
            .map(|n| format!("{scheme}://{n}:{port}"))
            .collect();
        origins.extend(allow_origins.iter().map(|o| normalize(o)));
        Guard {
            hosts,
            origins,
            scheme,
        }
    }

    /// True when `host` (a `Host` header value) names this server.
    pub fn host_allowed(&self, host: &str) -> bool {
        let host = normalize(host);
        self.hosts.contains(&host)
    }

    /// True when a WebSocket upgrade with this `Origin` may proceed; `host`
    /// is the request's (already accepted) `Host`.
    pub fn origin_allowed(&self, host: &str, origin: &str) -> bool {
        let origin = normalize(origin);
        origin == format!("{}://{}", self.scheme, normalize(host)) || self.origins.contains(&origin)
    }
}

fn forbidden(why: String) -> Response {
    tracing::warn!("403: {why}");
    (StatusCode::FORBIDDEN, why).into_response()
}

/// The middleware applying the `Host` check to every request and the
/// `Origin` check to WebSocket upgrades.
pub async fn guard(State(guard): State<Arc<Guard>>, request: Request, next: Next) -> Response {
    // Every Host header (and the URI's authority) must name this server: a
    // proxy or a server may read another one than the first.
    let mut hosts: Vec<String> = Vec::new();
    for v in request.headers().get_all(header::HOST) {
        match v.to_str() {
            Ok(h) => hosts.push(h.to_string()),
            Err(_) => return forbidden("a Host header that is not text".into()),
        }
    }
    if let Some(a) = request.uri().authority() {
        hosts.push(a.to_string());
    }
    let Some(host) = hosts.first().cloned() else {
        return forbidden("no Host header".into());
    };
    if let Some(bad) = hosts.iter().find(|h| !guard.host_allowed(h)) {
        return forbidden(format!(
            "Host {bad:?} is not this server (DNS rebinding guard)"
        ));
    }
    let is_upgrade = request
        .headers()
        .get(header::UPGRADE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
    if is_upgrade {
        for origin in request.headers().get_all(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("<not text>");
            if !guard.origin_allowed(&host, origin) {
                return forbidden(format!(
                    "WebSocket from Origin {origin:?} refused (not this server's page; see --allow-origin)"
                ));
            }
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard_for(listen: &str) -> Guard {
        Guard::new(
            listen.parse().unwrap(),
            false,
            &[],
            &["http://localhost:5173/".into()],
        )
    }

    #[test]
    fn loopback_names_with_the_port_are_the_only_hosts() {
        let g = guard_for("127.0.0.1:8123");
        for ok in [
            "127.0.0.1:8123",
            "localhost:8123",
            "LOCALHOST:8123",
            "[::1]:8123",
        ] {
            assert!(g.host_allowed(ok), "{ok}");
        }
        for bad in [
            "evil.example:8123",
            "127.0.0.1:8124",
            "localhost",
            "127.0.0.1",
            "127.0.0.2:8123",
            "",
        ] {
            assert!(!g.host_allowed(bad), "{bad}");
        }
    }

    #[test]
    fn own_and_allowed_origins_only() {
        let g = guard_for("127.0.0.1:8123");
        assert!(g.origin_allowed("127.0.0.1:8123", "http://127.0.0.1:8123"));
        assert!(g.origin_allowed("localhost:8123", "http://localhost:8123"));
        assert!(g.origin_allowed("localhost:8123", "http://localhost:5173"));
        for bad in [
            "http://evil.example",
            "null",
            "https://127.0.0.1:8123.evil",
            "http://127.0.0.1:9999",
        ] {
            assert!(!g.origin_allowed("127.0.0.1:8123", bad), "{bad}");
        }
    }

    #[test]
    fn over_tls_the_own_origin_is_https() {
        let g = Guard::new(
            "0.0.0.0:8443".parse().unwrap(),
            true,
            &["lab-pc.local".into()],
            &[],
        );
        assert!(g.origin_allowed("lab-pc.local:8443", "https://lab-pc.local:8443"));
        assert!(g.origin_allowed("localhost:8443", "https://localhost:8443"));
        // A plain-HTTP page is not this server's page (a downgrade).
        assert!(!g.origin_allowed("lab-pc.local:8443", "http://lab-pc.local:8443"));
        assert!(!g.origin_allowed("localhost:8443", "http://localhost:8443"));
    }

    #[test]
    fn tokens_are_long_random_and_compared_exactly() {
        let a = random_token().unwrap();
        let b = random_token().unwrap();
        assert_eq!(a.len(), 48);
        assert_ne!(a, b);
        assert!(token_matches(&a, &a.clone()));
        assert!(!token_matches(&a, &b));
        assert!(!token_matches(&a, &a[..47]));
        assert!(!token_matches(&a, ""));
        assert!(!token_matches("", ""));
    }
}

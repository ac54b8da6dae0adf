//! Serving the router: the listening socket, connection hygiene and TLS.
//!
//! The connection layer is axum-server's (hyper-util underneath): its
//! first-request timeout bounds a connection that never sends a request
//! (hyper's protocol detection has no timeout of its own), hyper's
//! `header_read_timeout` bounds half-sent headers and idle keep-alive
//! connections, the TLS acceptor bounds the handshake, and a
//! [`Handle`] shuts down gracefully. What axum-server lacks is a cap on
//! open connections; [`CappedAcceptor`] adds it as the innermost acceptor,
//! holding a semaphore permit for as long as the TCP stream lives (an
//! upgraded WebSocket included). A WebSocket's own limits (frame sizes, a
//! hello deadline) are the application's.

use axum::Router;
pub use axum_server::Handle;
use axum_server::accept::Accept;
use axum_server::tls_rustls::{RustlsAcceptor, RustlsConfig};
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// What a connection may cost before it has proved anything: the
/// defaults hold a flood of silent connections to a bounded memory and let
/// the page in beside it (docs/protocol.md, "Connections").
#[derive(Clone, Debug)]
pub struct Limits {
    /// Open connections at most (`--max-connections`); past it a new one
    /// is closed at once and a line is logged.
    pub max_connections: usize,
    /// A connection must complete its TLS handshake and each request's
    /// headers within this (`--request-timeout`); an idle keep-alive
    /// connection is closed after it.
    pub request_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: 4096,
            request_timeout: Duration::from_secs(10),
        }
    }
}

impl Limits {
    /// `max_connections` and `request_timeout`, after raising the
    /// open-file limit to fit the cap ([`raise_open_files`]); where the OS
    /// allows fewer descriptors, the cap is lowered to fit and a line says so.
    pub fn fitted(max_connections: u64, request_timeout: Duration) -> Limits {
        let mut max = max_connections;
        if let Some(files) = raise_open_files(max + RESERVED_FILES) {
            let fit = files.saturating_sub(RESERVED_FILES).max(8);
            if fit < max {
                tracing::warn!(
                    "--max-connections {max}: the open-file limit is {files}; capping connections at {fit}"
                );
                max = fit;
            }
        }
        Limits {
            max_connections: usize::try_from(max).unwrap_or(usize::MAX),
            request_timeout,
        }
    }
}

/// The listening socket; with `send_buffer`, every connection accepted on it
/// inherits that kernel send buffer (instead of the OS's autotuned one).
pub fn listen(addr: SocketAddr, send_buffer: Option<u32>) -> io::Result<tokio::net::TcpListener> {
    let socket = if addr.is_ipv4() {
        tokio::net::TcpSocket::new_v4()?
    } else {
        tokio::net::TcpSocket::new_v6()?
    };
    // As TcpListener::bind does: a restarted server gets its port back at once.
    #[cfg(unix)]
    socket.set_reuseaddr(true)?;
    if let Some(bytes) = send_buffer {
        socket.set_send_buffer_size(bytes)?;
    }
    socket.bind(addr)?;
    socket.listen(1024)
}

/// Raises this process's open-file limit to its hard limit (at most
/// `wanted`), so that the connection cap, not the OS's default 1,024
/// descriptors, is what bounds connections. Returns the soft limit now in
/// force (`None` where the OS has no such limit).
pub fn raise_open_files(wanted: u64) -> Option<u64> {
    #[cfg(unix)]
    {
        use nix::sys::resource::{Resource, getrlimit, setrlimit};
        let (soft, hard) = getrlimit(Resource::RLIMIT_NOFILE).ok()?;
        let target = wanted.min(hard).max(soft);
        if target > soft && setrlimit(Resource::RLIMIT_NOFILE, target, hard).is_ok() {
            return Some(target);
        }
        Some(soft)
    }
    #[cfg(not(unix))]
    {
        let _ = wanted;
        None
    }
}

/// Descriptors kept free of connections: the serial ports, scan files,
/// the log.
pub const RESERVED_FILES: u64 = 64;

/// Serves `app` on `listener` until `handle` shuts it down, within
/// `limits`; with `tls`, as HTTPS (and WSS).
pub async fn serve(
    listener: tokio::net::TcpListener,
    app: Router,
    limits: &Limits,
    tls: Option<RustlsConfig>,
    handle: Handle<SocketAddr>,
) -> io::Result<()> {
    let capped = CappedAcceptor::new(limits.max_connections);
    let make = app.into_make_service();
    let server = axum_server::Server::from_listener(listener);
    match tls {
        None => {
            within(server.acceptor(capped), limits, handle)
                .serve(make)
                .await
        }
        Some(config) => {
            let acceptor = RustlsAcceptor::new(config)
                .handshake_timeout(limits.request_timeout)
                .acceptor(capped);
            within(server.acceptor(acceptor), limits, handle)
                .serve(make)
                .await
        }
    }
}

/// The server with `limits`' timeouts and shut down by `handle`.
fn within<Acc>(
    server: axum_server::Server<SocketAddr, Acc>,
    limits: &Limits,
    handle: Handle<SocketAddr>,
) -> axum_server::Server<SocketAddr, Acc> {
    let mut server = server
        .handle(handle)
        .first_request_timeout(limits.request_timeout);
    server
        .http_builder()
        .http1()
        .header_read_timeout(limits.request_timeout);
    server
}

/// An acceptor that lets at most `max` connections be open at once: past
/// that a new connection is closed at once, and a line is logged (at most
/// every [`CAP_LOG_EVERY`]) saying how many were refused.
#[derive(Clone, Debug)]
pub struct CappedAcceptor {
    permits: Arc<Semaphore>,
    max: usize,
    refused: Arc<AtomicU64>,
    logged: Arc<Mutex<Option<Instant>>>,
}

/// How often the connection-cap line is logged while the cap is reached.
pub const CAP_LOG_EVERY: Duration = Duration::from_secs(10);

impl CappedAcceptor {
    pub fn new(max: usize) -> CappedAcceptor {
        CappedAcceptor {
            permits: Arc::new(Semaphore::new(max)),
            max,
            refused: Arc::new(AtomicU64::new(0)),
            logged: Arc::new(Mutex::new(None)),
        }
    }

    fn refuse(&self, stream: &TcpStream) {
        let refused = self.refused.fetch_add(1, Ordering::Relaxed) + 1;
        let mut logged = self.logged.lock().unwrap_or_else(|e| e.into_inner());
        if logged.is_none_or(|at| at.elapsed() >= CAP_LOG_EVERY) {
            *logged = Some(Instant::now());
            let peer = stream
                .peer_addr()
                .map_or_else(|_| "?".to_string(), |a| a.to_string());
            tracing::warn!(
                "connection cap reached: {} connections are open; refusing new ones \
                 (the latest from {peer}; {refused} refused since start; see --max-connections)",
                self.max
            );
        }
    }
}

impl<S> Accept<TcpStream, S> for CappedAcceptor {
    type Stream = Capped<TcpStream>;
    type Service = S;
    type Future = std::future::Ready<io::Result<(Capped<TcpStream>, S)>>;

    fn accept(&self, stream: TcpStream, service: S) -> Self::Future {
        match self.permits.clone().try_acquire_owned() {
            Ok(permit) => std::future::ready(Ok((
                Capped {
                    inner: stream,
                    _permit: permit,
                },
                service,
            ))),
            Err(_) => {
                self.refuse(&stream);
                std::future::ready(Err(io::Error::other("connection cap reached")))
            }
        }
    }
}

/// A stream that holds one of the [`CappedAcceptor`]'s permits while open.
#[derive(Debug)]
pub struct Capped<S> {
    inner: S,
    _permit: OwnedSemaphorePermit,
}

impl<S: AsyncRead + Unpin> AsyncRead for Capped<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Capped<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
    tracing::info!("shutting down");
}

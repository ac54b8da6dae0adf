//! Serving a page on a lab network, hardened: what the lab bridge needs
//! between the TCP socket and its router.
//!
//! - [`conn`]: the listening socket, connection timeouts (first request,
//!   headers, TLS handshake), a cap on open connections, the open-file
//!   limit, graceful shutdown on Ctrl-C / SIGTERM;
//! - [`tls`]: the lab's certificate or a self-signed one kept on disk, with
//!   the fingerprint a user checks by eye;
//! - [`guard`]: the `Host` (DNS rebinding) and `Origin` (cross-site
//!   WebSocket) checks as axum middleware, and the start-up token's
//!   generation and constant-time comparison.
//!
//! Architecture invariant: this crate knows no scan, no instrument and no
//! protocol message; what a token unlocks and what a WebSocket may send
//! are the application's.

pub mod conn;
pub mod guard;
pub mod tls;

pub use conn::{Limits, serve, shutdown_signal};
pub use guard::{Guard, random_token, token_matches};

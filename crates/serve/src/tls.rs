//! TLS for LAN mode: the lab's own certificate, or a self-signed one
//! generated on first start and kept in the data directory.
//!
//! rustls (ring provider) serves it through axum-server; rcgen generates the
//! self-signed certificate. A browser cannot check a self-signed
//! certificate against an authority, so the server prints its SHA-256
//! fingerprint beside the start URL: the user compares it with what the
//! browser shows before accepting the certificate (RFC 6125 has no place
//! for a self-signed server; this is the SSH-style "trust on first use",
//! checked by eye).

use axum_server::tls_rustls::RustlsConfig;
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the certificate comes from.
#[derive(Clone, Debug)]
pub enum Source {
    /// The lab's own certificate chain and key, PEM (`--tls-cert`, `--tls-key`).
    Files { cert: PathBuf, key: PathBuf },
    /// A self-signed certificate for `names` (DNS names and IP addresses),
    /// kept in `dir` (`<data dir>/tls`) and reused while it names them all.
    SelfSigned { dir: PathBuf, names: Vec<String> },
}

/// A loaded certificate, ready to serve.
#[derive(Clone)]
pub struct Tls {
    pub config: RustlsConfig,
    /// SHA-256 of the leaf certificate's DER, as browsers show it
    /// (`AB:CD:…`, 32 pairs).
    pub fingerprint_sha256: String,
    /// What was loaded, for the start-up log: the files, or the
    /// self-signed certificate and whether it was generated just now.
    pub described: String,
}

impl std::fmt::Debug for Tls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tls")
            .field("fingerprint_sha256", &self.fingerprint_sha256)
            .field("described", &self.described)
            .finish_non_exhaustive()
    }
}

/// The self-signed certificate's files in its directory.
pub const CERT_FILE: &str = "cert.pem";
pub const KEY_FILE: &str = "key.pem";
/// The names the stored self-signed certificate was made for, one a line.
pub const NAMES_FILE: &str = "names.txt";

/// Loads (or, self-signed, generates) the certificate.
pub fn load(source: &Source) -> anyhow::Result<Tls> {
    let (cert_pem, key_pem, described) = match source {
        Source::Files { cert, key } => {
            let read =
                |p: &Path| std::fs::read(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()));
            (
                read(cert)?,
                read(key)?,
                format!("certificate {}, key {}", cert.display(), key.display()),
            )
        }
        Source::SelfSigned { dir, names } => self_signed(dir, names)?,
    };
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(&cert_pem)
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("TLS certificate ({described}): {e}"))?;
    let Some(leaf) = chain.first() else {
        anyhow::bail!("TLS certificate ({described}): no CERTIFICATE block in the PEM");
    };
    let fingerprint_sha256 = fingerprint(leaf);
    let key = PrivateKeyDer::from_pem_slice(&key_pem)
        .map_err(|e| anyhow::anyhow!("TLS key ({described}): {e}"))?;
    // ring, not aws-lc-rs: no C/CMake toolchain beyond a C compiler for the
    // lab PC's build. rustls deprecates it for lacking post-quantum key
    // exchange; X25519 and the P-curves it offers are what browsers use.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| anyhow::anyhow!("TLS: {e}"))?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .map_err(|e| anyhow::anyhow!("TLS certificate and key ({described}): {e}"))?;
    // HTTP/1.1 only: the WebSocket upgrade is an HTTP/1.1 mechanism.
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Tls {
        config: RustlsConfig::from_config(Arc::new(config)),
        fingerprint_sha256,
        described,
    })
}

/// SHA-256 of a certificate's DER, as `AB:CD:…`.
pub fn fingerprint(der: &[u8]) -> String {
    let digest = ring::digest::digest(&ring::digest::SHA256, der);
    digest
        .as_ref()
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(":")
}

/// The stored self-signed certificate and key, generated first when there
/// is none or when it does not name every one of `names`.
fn self_signed(dir: &Path, names: &[String]) -> anyhow::Result<(Vec<u8>, Vec<u8>, String)> {
    let (cert_path, key_path, names_path) = (
        dir.join(CERT_FILE),
        dir.join(KEY_FILE),
        dir.join(NAMES_FILE),
    );
    let stored: Vec<String> = std::fs::read_to_string(&names_path)
        .map(|t| t.lines().map(str::to_string).collect())
        .unwrap_or_default();
    let covered = names.iter().all(|n| stored.contains(n));
    if covered && let (Ok(cert), Ok(key)) = (std::fs::read(&cert_path), std::fs::read(&key_path)) {
        return Ok((
            cert,
            key,
            format!("self-signed certificate {}", cert_path.display()),
        ));
    }
    let mut all = stored.clone();
    for n in names {
        if !all.contains(n) {
            all.push(n.clone());
        }
    }
    let generated = rcgen::generate_simple_self_signed(all.clone())
        .map_err(|e| anyhow::anyhow!("cannot generate a self-signed certificate: {e}"))?;
    let cert = generated.cert.pem();
    let key = generated.signing_key.serialize_pem();
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    write_private(&key_path, key.as_bytes())?;
    write_private(&cert_path, cert.as_bytes())?;
    write_private(&names_path, (all.join("\n") + "\n").as_bytes())?;
    let why = if stored.is_empty() {
        "generated now".to_string()
    } else {
        let new: Vec<&str> = names
            .iter()
            .filter(|n| !stored.contains(n))
            .map(String::as_str)
            .collect();
        format!(
            "generated now, because the previous one did not name {}; its fingerprint changed",
            new.join(", ")
        )
    };
    Ok((
        cert.into_bytes(),
        key.into_bytes(),
        format!(
            "self-signed certificate {} for {} ({why})",
            cert_path.display(),
            all.join(", ")
        ),
    ))
}

/// Writes a file readable by its owner only (0600), replacing it.
fn write_private(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The names a self-signed certificate for this server should carry: the
/// loopback names, the listen address when it is a specific one, every
/// `--allow-host` name (without its port), and this machine's host name.
pub fn names_for(listen: std::net::IpAddr, allow_hosts: &[String]) -> Vec<String> {
    let mut names = vec![
        "localhost".to_string(),
        "127.0.0.1".to_string(),
        "::1".to_string(),
    ];
    let mut add = |n: String| {
        if !n.is_empty() && !names.contains(&n) {
            names.push(n);
        }
    };
    if !listen.is_unspecified() {
        add(listen.to_string());
    }
    for h in allow_hosts {
        add(strip_port(h).to_ascii_lowercase());
    }
    #[cfg(unix)]
    if let Ok(host) = nix::unistd::gethostname()
        && let Some(host) = host.to_str()
    {
        add(host.to_ascii_lowercase());
    }
    names
}

/// `name:port` → `name`; `[v6]:port` → `v6`.
fn strip_port(host: &str) -> String {
    let host = host.trim();
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("").to_string();
    }
    match host.rsplit_once(':') {
        Some((name, port)) if !name.contains(':') && port.bytes().all(|b| b.is_ascii_digit()) => {
            name.to_string()
        }
        _ => host.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_is_sha256_of_the_der() {
        // FIPS 180-2, appendix B.1: SHA-256("abc").
        assert_eq!(
            fingerprint(b"abc"),
            "BA:78:16:BF:8F:01:CF:EA:41:41:40:DE:5D:AE:22:23:\
             B0:03:61:A3:96:17:7A:9C:B4:10:FF:61:F2:00:15:AD"
        );
    }

    #[test]
    fn host_names_lose_their_port() {
        assert_eq!(strip_port("lab-pc.local:8443"), "lab-pc.local");
        assert_eq!(strip_port("lab-pc.local"), "lab-pc.local");
        assert_eq!(strip_port("[fe80::1]:8443"), "fe80::1");
        assert_eq!(strip_port("10.0.0.5:80"), "10.0.0.5");
        let names = names_for("0.0.0.0".parse().unwrap(), &["Lab-PC.local:8443".into()]);
        assert!(names.contains(&"lab-pc.local".to_string()), "{names:?}");
        assert!(!names.contains(&"0.0.0.0".to_string()), "{names:?}");
    }
}

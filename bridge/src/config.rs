//! The bridge's settings, fixed at start-up (from the command line in
//! `main.rs`, or built directly by tests and benchmarks).

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

/// Everything the server needs besides the instrument, fixed at start-up.
#[derive(Clone, Debug)]
pub struct Config {
    /// Where the page comes from.
    pub site: Site,
    /// Where scans are stored, one directory per scan (`--data-dir`).
    pub data_dir: PathBuf,
    /// The address the server is bound to. Its port is the one the `Host`
    /// and `Origin` checks accept; set it from the listener after binding.
    pub listen: SocketAddr,
    /// The secret that `hello{token}` must present before any control
    /// command. Random (≥128 bits from the OS) unless given with `--token`.
    pub token: String,
    /// The read-only token: `hello{token}` with it makes a viewer, never an
    /// operator (the page's viewer link carries it). Random (192 bits) at
    /// every start.
    pub viewer_token: String,
    /// Allow clients without the token to connect read-only.
    pub allow_anonymous_viewers: bool,
    /// Extra origins (besides the bridge's own) whose pages may open the
    /// WebSocket, e.g. `http://localhost:5173` (`--allow-origin`).
    pub allow_origins: Vec<String>,
    /// Extra `Host` header values accepted (`--allow-host`), for a bridge
    /// listening on a non-loopback address and reached by a name.
    pub allow_hosts: Vec<String>,
    /// Capacity of the broadcast channel: how many events a slow client
    /// may fall behind before it is told to resync.
    pub event_capacity: usize,
    /// True when the page is served over TLS (`https://`, `wss://`): the
    /// bridge's own `Origin` is then `https://` + its host.
    pub tls: bool,
    /// Timeouts and caps on connections (docs/protocol.md, "Limits").
    pub limits: specula_serve::Limits,
    /// A WebSocket must send its `hello` within this (`--hello-timeout`),
    /// or it is closed with 1008 (unless anonymous viewers are allowed: it
    /// is a viewer from the start).
    pub hello_timeout: std::time::Duration,
}

/// Makes what the bridge writes private: the process's umask becomes 077
/// (027 with `group_readable`, for a shared lab group), so every scan
/// directory is created 0700 (0750) and every file 0600 (0640), and the
/// data directory itself is created, or set, 0700 (0750). Unix only.
pub fn private_files(data_dir: &std::path::Path, group_readable: bool) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use nix::sys::stat::{Mode, umask};
        use std::os::unix::fs::PermissionsExt;
        let (mask, dir) = if group_readable {
            (0o027, 0o750)
        } else {
            (0o077, 0o700)
        };
        umask(Mode::from_bits_truncate(mask));
        std::fs::create_dir_all(data_dir)?;
        std::fs::set_permissions(data_dir, std::fs::Permissions::from_mode(dir))?;
    }
    #[cfg(not(unix))]
    let _ = (data_dir, group_readable);
    Ok(())
}

/// Where the page (`index.html` and `web/`) is served from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Site {
    /// A directory holding `index.html` and `web/` (the repository root in
    /// development).
    Dir(PathBuf),
    /// The copy embedded in the binary (built with the `embed-site` feature,
    /// as `cargo xtask dist` does).
    Embedded,
}

impl std::fmt::Display for Site {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Site::Dir(root) => write!(f, "{}", root.display()),
            Site::Embedded => f.write_str("(embedded)"),
        }
    }
}

impl Config {
    /// Checks that `root` holds the page, so a wrong `--root` fails at start
    /// with a clear message instead of serving 404s. Other fields get their
    /// defaults: data in `./scans`, loopback port 8080, a random token.
    pub fn new(root: impl Into<PathBuf>) -> anyhow::Result<Config> {
        let root = root.into();
        let index = root.join("index.html");
        if !index.is_file() {
            anyhow::bail!(
                "{}: no index.html here; pass --root with the directory that holds index.html and web/",
                root.display()
            );
        }
        Config::with_site(Site::Dir(root))
    }

    /// The page embedded in this binary; an error when the binary was built
    /// without it.
    pub fn embedded() -> anyhow::Result<Config> {
        if !crate::site::EMBEDDED {
            anyhow::bail!(
                "this specula-bridge has no embedded page (it is built by `cargo xtask dist`); pass --root with the directory that holds index.html and web/"
            );
        }
        Config::with_site(Site::Embedded)
    }

    fn with_site(site: Site) -> anyhow::Result<Config> {
        Ok(Config {
            site,
            data_dir: PathBuf::from("scans"),
            listen: SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 8080),
            token: specula_serve::random_token()?,
            viewer_token: specula_serve::random_token()?,
            allow_anonymous_viewers: false,
            allow_origins: Vec::new(),
            allow_hosts: Vec::new(),
            event_capacity: 1024,
            tls: false,
            limits: specula_serve::Limits::default(),
            hello_timeout: std::time::Duration::from_secs(10),
        })
    }
}

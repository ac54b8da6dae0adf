//! Test harness: a real bridge (in-process axum server on a loopback port)
//! driving the real simulator over a pty through the real serial driver, and
//! a tokio-tungstenite client speaking the protocol.
#![allow(dead_code)]

use futures_util::{SinkExt, StreamExt};
use specula_bridge::{AppState, Config};
use specula_instrument::{Profile, Sample, SimConfig, SimHandle, spawn_simulator};
use specula_protocol::*;
use specula_scan::Opened;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

pub const TOKEN: &str = "test-token-0123456789abcdef";
/// Generous: a step that hangs fails the test instead of the suite.
pub const WAIT: Duration = Duration::from_secs(30);

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The built-in simulator profile with short timeouts, so that injected
/// stalls turn into timeouts in a fraction of a second.
pub fn fast_profile() -> Profile {
    let path = repo_root().join("crates/instrument/profiles/default.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replace("timeout_ms = 60000", "timeout_ms = 400")
        .replace("timeout_ms = 30000", "timeout_ms = 400")
        .replace("timeout_ms = 2000\n", "timeout_ms = 150\n")
        .replace("timeout_ms = 2000 ", "timeout_ms = 150 ");
    Profile::from_toml_str(&text, "fast test profile").unwrap()
}

pub struct Options {
    pub anonymous_viewers: bool,
    pub event_capacity: usize,
    pub sample: Sample,
    pub fast: f64,
    /// Tiny kernel send buffers on the server's sockets, so that a client
    /// that stops reading makes the server's writer block (and lag).
    pub tiny_send_buffers: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            anonymous_viewers: false,
            event_capacity: 1024,
            sample: Sample::S4,
            fast: 1000.0,
            tiny_send_buffers: false,
        }
    }
}

pub struct Bridge {
    pub addr: SocketAddr,
    pub state: Arc<AppState>,
    pub sim: SimHandle,
    pub data: tempfile::TempDir,
    server: tokio::task::JoinHandle<()>,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.server.abort();
    }
}

/// The exact simulator with `sample` on the stage, `fast` times faster, and
/// the real driver opened on its pty with [`fast_profile`].
pub async fn simulated_instrument(sample: Sample, fast: f64) -> (SimHandle, Opened) {
    let sim = spawn_simulator(
        SimConfig {
            sample,
            ..SimConfig::exact()
        }
        .fast(fast),
    )
    .await
    .unwrap();
    let dev = Opened::open(fast_profile(), Some(sim.path()), "test".into(), None, fast)
        .await
        .unwrap();
    (sim, dev)
}

pub async fn start(opts: Options) -> Bridge {
    let (sim, dev) = simulated_instrument(opts.sample, opts.fast).await;
    let data = tempfile::tempdir().unwrap();
    let send_buffer = opts.tiny_send_buffers.then_some(4096);
    let listener =
        specula_serve::conn::listen("127.0.0.1:0".parse().unwrap(), send_buffer).unwrap();
    let addr = listener.local_addr().unwrap();
    let mut config = Config::new(repo_root()).unwrap();
    config.data_dir = data.path().join("scans");
    config.listen = addr;
    config.token = TOKEN.into();
    config.allow_anonymous_viewers = opts.anonymous_viewers;
    config.event_capacity = opts.event_capacity;
    let state = AppState::new(config, Some(dev)).unwrap();
    let router = specula_bridge::router(state.clone());
    let limits = state.config.limits.clone();
    let server = tokio::spawn(async move {
        let handle = specula_serve::conn::Handle::new();
        let _ = specula_serve::serve(listener, router, &limits, None, handle).await;
    });
    Bridge {
        addr,
        state,
        sim,
        data,
        server,
    }
}

/// The status code of a raw HTTP/1.1 `GET path` on `s` with these header
/// lines (0: no status line within [`WAIT`]).
pub async fn http_status<S>(mut s: S, path: &str, headers: &[String]) -> u16
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut req = format!("GET {path} HTTP/1.1\r\n");
    for h in headers {
        req.push_str(h);
        req.push_str("\r\n");
    }
    req.push_str("Connection: close\r\n\r\n");
    if s.write_all(req.as_bytes()).await.is_err() {
        return 0;
    }
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(WAIT, s.read_to_end(&mut buf)).await;
    String::from_utf8_lossy(&buf)
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

/// `GET /` on the bridge at `addr` with its own Host: the status code.
pub async fn page_status(addr: SocketAddr) -> u16 {
    let s = TcpStream::connect(addr).await.unwrap();
    http_status(s, "/", &[format!("Host: {addr}")]).await
}

pub type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

pub struct Client {
    pub ws: Ws,
    next_id: u64,
    /// Events received while waiting for replies, not yet taken.
    pub backlog: std::collections::VecDeque<Event>,
}

pub fn ws_url(addr: SocketAddr) -> String {
    format!("ws://{addr}/ws")
}

/// Opens `/ws` with extra headers; the HTTP status on refusal.
pub async fn connect_with(addr: SocketAddr, headers: &[(&str, &str)]) -> Result<Client, u16> {
    connect_url(&ws_url(addr), headers).await
}

/// Opens `/ws?token=` (as the page does: frames up to 1 MiB).
pub async fn connect_authed(addr: SocketAddr) -> Client {
    connect_url(&format!("{}?token={TOKEN}", ws_url(addr)), &[])
        .await
        .unwrap()
}

/// Opens a WebSocket `url` with extra headers; the HTTP status on refusal.
pub async fn connect_url(url: &str, headers: &[(&str, &str)]) -> Result<Client, u16> {
    let mut req = url.into_client_request().unwrap();
    for (k, v) in headers {
        req.headers_mut().insert(
            tungstenite::http::HeaderName::from_bytes(k.as_bytes()).unwrap(),
            v.parse().unwrap(),
        );
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok((ws, _)) => Ok(Client {
            ws,
            next_id: 1,
            backlog: Default::default(),
        }),
        Err(tungstenite::Error::Http(r)) => Err(r.status().as_u16()),
        Err(e) => panic!("connect: {e}"),
    }
}

/// A client whose socket has a tiny receive buffer (to stall the server's
/// writer when this client stops reading).
pub async fn connect_tiny(addr: SocketAddr) -> Client {
    let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).unwrap();
    sock.set_recv_buffer_size(4096).unwrap();
    sock.connect(&addr.into()).unwrap();
    sock.set_nonblocking(true).unwrap();
    let stream = TcpStream::from_std(std::net::TcpStream::from(sock)).unwrap();
    let (ws, _) = tokio_tungstenite::client_async(ws_url(addr), MaybeTlsStream::Plain(stream))
        .await
        .unwrap();
    Client {
        ws,
        next_id: 1,
        backlog: Default::default(),
    }
}

pub async fn connect(addr: SocketAddr) -> Client {
    connect_with(addr, &[]).await.unwrap()
}

impl Client {
    /// The next server message.
    pub async fn recv(&mut self) -> ServerMessage {
        loop {
            let m = tokio::time::timeout(WAIT, self.ws.next())
                .await
                .expect("no message in time");
            match m {
                Some(Ok(Message::Text(t))) => {
                    return serde_json::from_str(t.as_str())
                        .unwrap_or_else(|e| panic!("bad server message {t}: {e}"));
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => continue,
                other => panic!("connection ended: {other:?}"),
            }
        }
    }

    pub async fn send_raw(&mut self, m: Message) {
        self.ws.send(m).await.unwrap();
    }

    /// The reply to the next raw frame (events are kept in the backlog).
    pub async fn reply_raw(&mut self, m: Message) -> (Option<u64>, Outcome) {
        self.send_raw(m).await;
        loop {
            match self.recv().await {
                ServerMessage::Reply { id, outcome, .. } => return (id, outcome),
                ServerMessage::Event { event, .. } => self.backlog.push_back(event),
            }
        }
    }

    /// Sends `command` and returns its reply's outcome.
    pub async fn request(&mut self, command: Command) -> Outcome {
        let id = self.next_id;
        self.next_id += 1;
        let text = serde_json::to_string(&Request::new(id, command)).unwrap();
        let (rid, outcome) = self.reply_raw(Message::text(text)).await;
        assert_eq!(rid, Some(id), "reply id");
        outcome
    }

    pub async fn ok(&mut self, command: Command) -> Reply {
        match self.request(command.clone()).await {
            Outcome::Ok(r) => r,
            Outcome::Error(e) => panic!("{command:?} failed: {e}"),
        }
    }

    pub async fn err(&mut self, command: Command) -> ProtocolError {
        match self.request(command.clone()).await {
            Outcome::Ok(r) => panic!("{command:?} should fail, got {r:?}"),
            Outcome::Error(e) => e,
        }
    }

    pub async fn hello(&mut self, token: Option<&str>) -> Reply {
        self.ok(Command::Hello {
            token: token.map(str::to_string),
        })
        .await
    }

    /// The next event (from the backlog first).
    pub async fn event(&mut self) -> Event {
        if let Some(e) = self.backlog.pop_front() {
            return e;
        }
        loop {
            if let ServerMessage::Event { event, .. } = self.recv().await {
                return event;
            }
        }
    }

    /// Events until one matches; returns it and everything before it.
    pub async fn until(&mut self, mut pred: impl FnMut(&Event) -> bool) -> (Event, Vec<Event>) {
        let mut seen = Vec::new();
        loop {
            let e = self.event().await;
            if pred(&e) {
                return (e, seen);
            }
            seen.push(e);
        }
    }

    /// Waits for the scan event with `state`; returns it and the events before.
    pub async fn until_state(&mut self, state: ScanState) -> (ScanSummary, Vec<Event>) {
        let (e, seen) = self
            .until(|e| matches!(e, Event::Scan { scan } if scan.state == state))
            .await;
        match e {
            Event::Scan { scan } => (scan, seen),
            _ => unreachable!(),
        }
    }

    /// Every stored point of a scan, paging through get_points.
    pub async fn all_points(&mut self, scan_id: &str) -> Vec<ScanPoint> {
        let mut out = Vec::new();
        let mut from = 0;
        loop {
            match self
                .ok(Command::GetPoints {
                    scan_id: scan_id.into(),
                    from_seq: from,
                    limit: Some(5000),
                })
                .await
            {
                Reply::Points {
                    points,
                    next_seq,
                    more,
                    ..
                } => {
                    out.extend(points);
                    from = next_seq;
                    if !more {
                        return out;
                    }
                }
                r => panic!("{r:?}"),
            }
        }
    }
}

/// An operator that controls the instrument.
pub async fn operator(addr: SocketAddr) -> Client {
    let mut c = connect_authed(addr).await;
    match c.hello(Some(TOKEN)).await {
        Reply::Welcome {
            role: Role::Operator,
            ..
        } => {}
        r => panic!("{r:?}"),
    }
    let _ = c.ok(Command::TakeControl).await;
    c
}

/// A small in-plane plan: θi = 30°, θr from 0 by 2° (`n` angles, no fine
/// window), one λ per entry of `lambdas`, s and p.
pub fn plan(n_theta_r: usize, lambdas: &[f64]) -> ScanPlan {
    ScanPlan {
        name: "test".into(),
        sample: "4#".into(),
        wavelengths_nm: Steps::List(lambdas.to_vec()),
        theta_i_deg: Steps::List(vec![30.0]),
        theta_r: ThetaRGrid {
            min_deg: 0.0,
            max_deg: 2.0 * (n_theta_r as f64 - 1.0),
            fine_step_deg: 1.0,
            coarse_step_deg: 2.0,
            fine_half_width_deg: 0.0,
        },
        phi_i_deg: Steps::List(vec![0.0]),
        phi_r: None,
        polarizations: vec![Polarization::S, Polarization::P],
        order: vec![
            Dim::Wavelength,
            Dim::ThetaI,
            Dim::PhiI,
            Dim::Polarization,
            Dim::ThetaR,
        ],
        integration_ms: 1.0,
        averages: 1,
        repeats: 1,
    }
}

pub async fn start_scan(c: &mut Client, plan: ScanPlan) -> String {
    match c.ok(Command::StartScan { plan }).await {
        Reply::ScanStarted { scan_id } => scan_id,
        r => panic!("{r:?}"),
    }
}

/// The points in `events.jsonl`, parsed line by line.
pub fn file_points(dir: &Path) -> Vec<ScanPoint> {
    let text = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

pub fn points_of(events: &[Event]) -> Vec<ScanPoint> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Point { point, .. } => Some(point.clone()),
            _ => None,
        })
        .collect()
}

/// Asserts seqs are exactly 0..n, in order.
pub fn assert_exact_seqs(points: &[ScanPoint], n: u64) {
    let seqs: Vec<u64> = points.iter().map(|p| p.seq).collect();
    assert_eq!(
        seqs,
        (0..n).collect::<Vec<_>>(),
        "every seq exactly once, in order"
    );
}

/// The real `specula-bridge` binary (`--simulate`), on a free port and
/// `data` as its data directory. Its stderr (the log) is echoed and kept in
/// `log`. Dropping it kills and reaps the process.
pub struct Running {
    pub child: std::process::Child,
    pub addr: SocketAddr,
    pub log: Arc<std::sync::Mutex<Vec<String>>>,
    /// The start URL it printed (`http://…/?token=…`, or `https://`).
    pub start_url: String,
    /// The TLS fingerprint it printed beside the URL, when serving TLS.
    pub fingerprint: Option<String>,
    _stdout: Option<std::io::BufReader<std::process::ChildStdout>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        // Never leave a bridge behind, whatever the test did.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Running {
    /// SIGKILL, and wait until the process is gone.
    pub fn kill_9(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Resident memory of the bridge process, in bytes (Linux).
    pub fn rss_bytes(&self) -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).unwrap();
        let kb: u64 = status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap();
        kb * 1024
    }

    /// The log lines so far that contain `needle`.
    pub fn log_lines(&self, needle: &str) -> Vec<String> {
        let log = self.log.lock().unwrap();
        log.iter().filter(|l| l.contains(needle)).cloned().collect()
    }
}

pub fn spawn_bridge(data: &Path) -> Running {
    spawn_bridge_with(
        data,
        &["--sim-exact", "--sim-sample", "4#", "--sim-fast", "100"],
        "warn",
    )
}

/// As [`spawn_bridge`], with these arguments after `--simulate`, `--port 0`
/// and the token, and this `RUST_LOG`.
pub fn spawn_bridge_with(data: &Path, args: &[&str], log: &str) -> Running {
    use std::io::{BufRead, BufReader};
    use std::process::{Command as Proc, Stdio};
    let child = Proc::new(env!("CARGO_BIN_EXE_specula-bridge"))
        .args(["--simulate", "--port", "0", "--token", TOKEN])
        .args(args)
        .arg("--root")
        .arg(repo_root())
        .arg("--data-dir")
        .arg(data)
        .env("RUST_LOG", log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // From here on, Drop kills and reaps the child whatever happens.
    let mut running = Running {
        child,
        addr: ([0, 0, 0, 0], 0).into(),
        log: Default::default(),
        start_url: String::new(),
        fingerprint: None,
        _stdout: None,
    };
    let stderr = BufReader::new(running.child.stderr.take().unwrap());
    let log = running.log.clone();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            eprintln!("bridge: {line}");
            log.lock().unwrap().push(line);
        }
    });
    let mut stdout = BufReader::new(running.child.stdout.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            stdout.read_line(&mut line).unwrap() > 0,
            "the bridge exited before printing its URL"
        );
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://") || w.starts_with("https://"));
        if let Some(url) = url {
            // http://127.0.0.1:PORT/?token=…
            assert!(url.ends_with(&format!("/?token={TOKEN}")), "{url}");
            let hostport = url.split("://").nth(1).unwrap().split('/').next().unwrap();
            running.addr = hostport.parse().unwrap();
            running.start_url = url.to_string();
            if url.starts_with("https://") {
                // Beside the URL: "TLS certificate SHA-256 fingerprint: AB:…".
                let mut l = String::new();
                stdout.read_line(&mut l).unwrap();
                running.fingerprint = l.split_whitespace().last().map(str::to_string);
            }
            running._stdout = Some(stdout);
            return running;
        }
    }
}

/// Starts a 180-point scan on a bridge binary over `data` and kills it
/// (SIGKILL) as soon as point `seq` is announced: the scan's id, its total,
/// and the events received up to and including that point's.
pub async fn kill_9_at_point(data: &Path, seq: u64) -> (String, u64, Vec<Event>) {
    kill_9_at_point_of(data, plan(45, &[1300.0, 1550.0]), seq).await
}

/// [`kill_9_at_point`] with this plan.
pub async fn kill_9_at_point_of(
    data: &Path,
    plan: ScanPlan,
    seq: u64,
) -> (String, u64, Vec<Event>) {
    let mut bridge = spawn_bridge(data);
    let mut c = operator(bridge.addr).await;
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let (p, mut before) = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == seq))
        .await;
    before.push(p);
    bridge.kill_9();
    (id, total, before)
}

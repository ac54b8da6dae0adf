//! Scan persistence: one directory per scan under the data directory.
//!
//! ```text
//! scans/<scan_id>/run.json      plan, instrument, constants, references, state, counts
//! scans/<scan_id>/events.jsonl  one ScanPoint per line, seq 0, 1, 2, … in order
//! ```
//!
//! - A point is appended to `events.jsonl` and `fdatasync`ed before anybody
//!   hears of it (broadcast or reply), so every point a client ever saw is on
//!   disk.
//! - `run.json` is replaced atomically: written to `run.json.tmp`, fsynced,
//!   renamed over `run.json`, then the directory is fsynced. A crash leaves
//!   either the old or the new file, never a torn one.
//! - `events.jsonl` is the truth for which points exist; the `done` count in
//!   `run.json` is refreshed at state changes and every few seconds.
//! - After a crash, [`recover_events`] keeps the longest prefix of complete,
//!   parseable lines numbered 0, 1, 2, … and truncates the rest (a torn last
//!   line from a crash mid-write: that point was never acknowledged, and is
//!   measured again on resume).

use serde::{Deserialize, Serialize};
use specula_protocol::{ReferenceReading, ScanPlan, ScanPoint, ScanState, ScanSummary, Timing};
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

/// The `format` value of a `run.json`.
pub const RUN_FORMAT: &str = "specula-scan-run v1";
pub const RUN_FILE: &str = "run.json";
pub const EVENTS_FILE: &str = "events.jsonl";

/// The content of `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFile {
    pub format: String,
    pub scan_id: String,
    pub created_unix_ms: u64,
    pub updated_unix_ms: u64,
    pub state: ScanState,
    pub reason: Option<String>,
    /// The client that paused or aborted the scan (see [`ScanSummary`]).
    #[serde(default)]
    pub stopped_by_client: Option<u64>,
    /// Points stored (as of `updated_unix_ms`; `events.jsonl` is the truth).
    pub done: u64,
    pub total: u64,
    pub plan: ScanPlan,
    /// The instrument: profile name and text, identity, constants.
    pub instrument: serde_json::Value,
    /// Ω_r used for Eq. (1), sr.
    pub omega_r_sr: f64,
    /// The speeds used for the estimate.
    pub timing: Timing,
    /// L_o and L_dark per (λ, analyzer), once measured.
    #[serde(default)]
    pub references: Vec<ReferenceReading>,
}

impl RunFile {
    pub fn summary(&self) -> ScanSummary {
        ScanSummary {
            scan_id: self.scan_id.clone(),
            name: self.plan.name.clone(),
            sample: self.plan.sample.clone(),
            state: self.state,
            reason: self.reason.clone(),
            stopped_by_client: self.stopped_by_client,
            done: self.done,
            total: self.total,
            created_unix_ms: self.created_unix_ms,
        }
    }
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}

/// A new scan id: `YYYYMMDD-HHMMSS-xxxx` (UTC, 4 random hex digits).
pub fn new_scan_id() -> String {
    let secs = (now_ms() / 1000) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let mut r = [0u8; 2];
    let _ = getrandom::fill(&mut r);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-{:02x}{:02x}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        r[0],
        r[1]
    )
}

/// True for ids the bridge could have made (no path separators, no dots).
pub fn is_valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 64
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

fn fsync_dir(dir: &Path) -> io::Result<()> {
    File::open(dir)?.sync_all()
}

/// Replaces `dir/run.json` atomically (temp file, fsync, rename, fsync dir).
pub fn write_run(dir: &Path, run: &RunFile) -> io::Result<()> {
    let tmp = dir.join("run.json.tmp");
    let text = serde_json::to_vec_pretty(run).map_err(io::Error::other)?;
    {
        let mut f = File::create(&tmp)?;
        f.write_all(&text)?;
        f.write_all(b"\n")?;
        f.sync_all()?;
    }
    fs::rename(&tmp, dir.join(RUN_FILE))?;
    fsync_dir(dir)
}

/// Reads `dir/run.json`.
pub fn read_run(dir: &Path) -> io::Result<RunFile> {
    let text = fs::read(dir.join(RUN_FILE))?;
    let run: RunFile = serde_json::from_slice(&text).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}: {e}", dir.join(RUN_FILE).display()),
        )
    })?;
    if run.format != RUN_FORMAT {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{}: format {:?}, expected {RUN_FORMAT:?}",
                dir.join(RUN_FILE).display(),
                run.format
            ),
        ));
    }
    Ok(run)
}

/// Creates `data_dir/<id>/` with an empty `events.jsonl` and `run.json`.
pub fn create_scan(data_dir: &Path, run: &RunFile) -> io::Result<PathBuf> {
    fs::create_dir_all(data_dir)?;
    let dir = data_dir.join(&run.scan_id);
    fs::create_dir(&dir)?;
    File::create(dir.join(EVENTS_FILE))?.sync_all()?;
    write_run(&dir, run)?;
    fsync_dir(data_dir)?;
    Ok(dir)
}

/// The append-only point log of one scan.
#[derive(Debug)]
pub struct EventLog {
    file: File,
}

impl EventLog {
    /// Opens `dir/events.jsonl` for appending.
    pub fn open(dir: &Path) -> io::Result<EventLog> {
        let file = OpenOptions::new()
            .append(true)
            .create(true)
            .open(dir.join(EVENTS_FILE))?;
        Ok(EventLog { file })
    }

    /// Appends one point as a line and waits until it is on disk.
    pub fn append(&mut self, point: &ScanPoint) -> io::Result<()> {
        let mut line = serde_json::to_vec(point).map_err(io::Error::other)?;
        line.push(b'\n');
        self.file.write_all(&line)?;
        self.file.sync_data()
    }
}

/// Parses one stored line (without its newline).
fn parse_line(line: &[u8]) -> Option<ScanPoint> {
    serde_json::from_slice(line).ok()
}

/// After a crash: keeps the longest prefix of complete lines that parse as
/// points numbered 0, 1, 2, …; truncates anything after it (and fsyncs).
/// Returns the number of points kept and the bytes cut.
pub fn recover_events(dir: &Path) -> io::Result<(u64, u64)> {
    let path = dir.join(EVENTS_FILE);
    let mut bytes = Vec::new();
    match File::open(&path) {
        Ok(mut f) => {
            f.read_to_end(&mut bytes)?;
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            File::create(&path)?.sync_all()?;
            return Ok((0, 0));
        }
        Err(e) => return Err(e),
    }
    let mut good_len = 0usize;
    let mut count = 0u64;
    let mut rest = &bytes[..];
    while let Some(nl) = rest.iter().position(|b| *b == b'\n') {
        match parse_line(&rest[..nl]) {
            Some(p) if p.seq == count => {
                count += 1;
                good_len += nl + 1;
                rest = &rest[nl + 1..];
            }
            _ => break,
        }
    }
    let cut = (bytes.len() - good_len) as u64;
    if cut > 0 {
        let f = OpenOptions::new().write(true).open(&path)?;
        f.set_len(good_len as u64)?;
        f.sync_all()?;
    }
    Ok((count, cut))
}

/// Stored points with `from_seq ≤ seq < upto`, at most `limit` of them.
/// Lines still being written (no newline yet) are ignored.
pub fn read_points(dir: &Path, from_seq: u64, upto: u64, limit: u64) -> io::Result<Vec<ScanPoint>> {
    let f = File::open(dir.join(EVENTS_FILE))?;
    let mut reader = BufReader::new(f);
    let mut out = Vec::new();
    let mut line = Vec::new();
    let mut index = 0u64;
    while index < upto && (out.len() as u64) < limit {
        line.clear();
        let n = reader.read_until(b'\n', &mut line)?;
        if n == 0 || line.last() != Some(&b'\n') {
            break;
        }
        if index >= from_seq {
            let p = parse_line(&line[..line.len() - 1]).ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("{}: line {} is not a point", EVENTS_FILE, index + 1),
                )
            })?;
            out.push(p);
        }
        index += 1;
    }
    Ok(out)
}

/// Every scan directory under `data_dir` with a readable `run.json`, its
/// point log recovered. Scans that were running or paused when the bridge
/// stopped are marked interrupted (and `run.json` rewritten). Unreadable
/// directories are logged and left alone.
pub fn load_all(data_dir: &Path) -> io::Result<Vec<(PathBuf, RunFile)>> {
    let mut out = Vec::new();
    let entries = match fs::read_dir(data_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        let dir = entry.path();
        if !dir.is_dir() || !dir.join(RUN_FILE).is_file() {
            continue;
        }
        let mut run = match read_run(&dir) {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!("skipping scan directory {}: {e}", dir.display());
                continue;
            }
        };
        if !is_valid_id(&run.scan_id) || entry.file_name().to_str() != Some(run.scan_id.as_str()) {
            tracing::warn!(
                "skipping {}: scan_id {:?} does not match the directory",
                dir.display(),
                run.scan_id
            );
            continue;
        }
        let (count, cut) = recover_events(&dir)?;
        if cut > 0 {
            tracing::warn!(scan = %run.scan_id, "cut {cut} bytes of an unfinished point from {EVENTS_FILE}");
        }
        let mut changed = run.done != count;
        run.done = count;
        if matches!(run.state, ScanState::Running | ScanState::Paused) {
            run.state = ScanState::Interrupted;
            run.stopped_by_client = None;
            run.reason = Some(format!(
                "the bridge stopped while the scan was open; resume continues at point {count} of {}",
                run.total
            ));
            changed = true;
        }
        if changed {
            run.updated_unix_ms = now_ms();
            write_run(&dir, &run)?;
        }
        out.push((dir, run));
    }
    out.sort_by(|a, b| {
        a.1.created_unix_ms
            .cmp(&b.1.created_unix_ms)
            .then(a.1.scan_id.cmp(&b.1.scan_id))
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use specula_protocol::Polarization;

    fn point(seq: u64) -> ScanPoint {
        ScanPoint {
            seq,
            theta_i_deg: 30.0,
            phi_i_deg: 0.0,
            theta_r_deg: seq as f64,
            phi_r_deg: 180.0,
            lambda_nm: 1550.0,
            polarization: Polarization::P,
            repeat: 0,
            signal: 1.25,
            dark: 0.5,
            reference: 100.0,
            brdf: 0.1,
        }
    }

    fn run(id: &str) -> RunFile {
        RunFile {
            format: RUN_FORMAT.into(),
            scan_id: id.into(),
            created_unix_ms: 1,
            updated_unix_ms: 1,
            state: ScanState::Running,
            reason: None,
            stopped_by_client: None,
            done: 0,
            total: 10,
            plan: ScanPlan::quick_survey_1550("4#"),
            instrument: serde_json::json!({"profile": "sim"}),
            omega_r_sr: 1e-3,
            timing: Timing::default(),
            references: vec![],
        }
    }

    #[test]
    fn a_torn_last_line_is_cut_and_the_scan_marked_interrupted() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = create_scan(tmp.path(), &run("s-1")).unwrap();
        let mut log = EventLog::open(&dir).unwrap();
        for seq in 0..3 {
            log.append(&point(seq)).unwrap();
        }
        drop(log);
        let full = fs::read(dir.join(EVENTS_FILE)).unwrap();
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.join(EVENTS_FILE))
            .unwrap();
        f.write_all(br#"{"seq":3,"theta_i_deg":30.0,"phi_i"#)
            .unwrap();
        drop(f);
        let all = load_all(tmp.path()).unwrap();
        assert_eq!(all.len(), 1);
        let (_, r) = &all[0];
        assert_eq!((r.state, r.done), (ScanState::Interrupted, 3));
        assert!(r.reason.as_deref().unwrap().contains("point 3"));
        assert_eq!(
            fs::read(dir.join(EVENTS_FILE)).unwrap(),
            full,
            "exactly the torn bytes are cut"
        );
        assert_eq!(
            read_run(&dir).unwrap().state,
            ScanState::Interrupted,
            "run.json rewritten"
        );
        assert_eq!(
            read_points(&dir, 1, 3, 100).unwrap(),
            vec![point(1), point(2)]
        );
        assert_eq!(read_points(&dir, 0, 3, 1).unwrap(), vec![point(0)]);
    }

    #[test]
    fn a_duplicate_or_out_of_order_seq_ends_the_kept_prefix() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = create_scan(tmp.path(), &run("s-2")).unwrap();
        let mut log = EventLog::open(&dir).unwrap();
        for seq in [0, 1, 1, 2] {
            log.append(&point(seq)).unwrap();
        }
        assert_eq!(recover_events(&dir).unwrap().0, 2);
    }

    #[test]
    fn ids_cannot_name_other_paths() {
        assert!(is_valid_id(&new_scan_id()));
        assert_eq!(new_scan_id().len(), "20260101-000000-abcd".len());
        for bad in ["", "..", "a/b", "a\\b", "a.b", &"x".repeat(65)] {
            assert!(!is_valid_id(bad), "{bad}");
        }
    }

    #[test]
    fn unreadable_run_files_are_skipped_not_deleted() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("junk");
        fs::create_dir(&d).unwrap();
        fs::write(d.join(RUN_FILE), b"{not json").unwrap();
        assert!(load_all(tmp.path()).unwrap().is_empty());
        assert!(d.join(RUN_FILE).is_file());
    }
}

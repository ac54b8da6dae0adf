//! Issue #16, item 5: a full disk pauses the scan, keeps every stored point,
//! and `resume_scan` finishes it in the same process once space is freed.
//!
//! The disk is real: a small tmpfs mounted over the data directory (this
//! needs root; without it the test says so and skips) and filled by a file
//! until the kernel answers ENOSPC.

mod common;

use common::*;
use specula_protocol::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command as Proc;

/// A tmpfs of `size_kib` KiB mounted on a fresh directory; unmounted on drop.
struct Tmpfs {
    dir: PathBuf,
    _parent: tempfile::TempDir,
}

impl Tmpfs {
    /// `None` (and why, printed) when this process may not mount.
    fn mount(size_kib: u64) -> Option<Tmpfs> {
        let uid = Proc::new("id").arg("-u").output().ok()?;
        if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
            eprintln!("SKIPPED: mounting a tmpfs to fill the disk needs root");
            return None;
        }
        let parent = tempfile::tempdir().unwrap();
        let dir = parent.path().join("scans");
        std::fs::create_dir(&dir).unwrap();
        let out = Proc::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
            .arg(&dir)
            .output()
            .unwrap();
        if !out.status.success() {
            eprintln!(
                "SKIPPED: cannot mount a tmpfs: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            return None;
        }
        Some(Tmpfs {
            dir,
            _parent: parent,
        })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Proc::new("umount").arg("-l").arg(&self.dir).status();
    }
}

/// Writes `path` until the filesystem is full (ENOSPC at one byte); returns
/// the bytes written.
fn fill(path: &Path) -> u64 {
    let mut f = std::fs::File::create(path).unwrap();
    let mut written = 0u64;
    for chunk in [65536usize, 4096, 1] {
        let buf = vec![0x55u8; chunk];
        loop {
            match f.write(&buf) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("filling {}: {e}", path.display()),
            }
        }
    }
    written
}

fn seqs_of(points: &[ScanPoint]) -> Vec<u64> {
    points.iter().map(|p| p.seq).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_pauses_the_scan_and_resume_finishes_it_once_space_is_freed() {
    let Some(disk) = Tmpfs::mount(1024) else {
        return;
    };
    let bridge = spawn_bridge(&disk.dir);
    let mut c = operator(bridge.addr).await;
    let plan = plan(45, &[1300.0, 1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let dir = disk.dir.join(&id);
    let (p, mut seen) = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 10))
        .await;
    seen.push(p);

    // The disk fills up under the running scan.
    let filler = disk.dir.join("filler");
    let filled = fill(&filler);
    eprintln!("filled the tmpfs with {filled} bytes");
    let (e, more) = c
        .until(|e| matches!(e, Event::Scan { scan } if scan.state != ScanState::Running))
        .await;
    seen.extend(more);
    let Event::Scan { scan: s } = e else {
        unreachable!()
    };
    assert_eq!(s.state, ScanState::Paused, "a full disk pauses: {s:?}");
    assert_eq!(s.stopped_by_client, None);
    let reason = s.reason.clone().unwrap_or_default();
    assert!(
        reason.contains("cannot store point")
            && reason.contains("No space left")
            && reason.contains("free space")
            && reason.contains("resume"),
        "{reason}"
    );
    let announced = points_of(&seen);
    assert!(
        announced.len() > 10 && (announced.len() as u64) < total,
        "{}",
        announced.len()
    );
    assert_eq!(
        s.done,
        announced.len() as u64,
        "every announced point counted"
    );
    // Every announced point is on disk; what follows it is at most a torn line.
    let bytes = std::fs::read(dir.join("events.jsonl")).unwrap();
    let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let torn = bytes.len() - complete;
    eprintln!(
        "at the pause: events.jsonl {} bytes, {} points, a torn tail of {torn} bytes",
        bytes.len(),
        announced.len()
    );
    // tmpfs allocates by 4 KiB pages: the append that found no page wrote
    // the part that fitted in its last one, unless the line began a page.
    assert!(torn > 0 || bytes.len() % 4096 == 0, "{torn}");
    let on_disk: Vec<ScanPoint> = std::str::from_utf8(&bytes[..complete])
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(on_disk, announced);

    // Resuming while the disk is still full is refused, and changes nothing.
    let e = c
        .err(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    assert!(
        e.message.contains("No space left") && e.message.contains("free space"),
        "{e}"
    );
    let listed = match c.ok(Command::ListScans).await {
        Reply::Scans { scans } => scans,
        r => panic!("{r:?}"),
    };
    assert_eq!(
        (listed[0].state, listed[0].done),
        (ScanState::Paused, announced.len() as u64)
    );

    // Space freed: the same process finishes the scan.
    std::fs::remove_file(&filler).unwrap();
    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (s, events) = c.until_state(ScanState::Finished).await;
    assert_eq!((s.done, s.total, s.reason.clone()), (total, total, None));
    let again = points_of(&events);
    assert_eq!(
        seqs_of(&again),
        (announced.len() as u64..total).collect::<Vec<_>>(),
        "the resume measures exactly the points not stored"
    );
    let text = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(text.ends_with('\n'));
    let all = file_points(&dir);
    assert_eq!(all.len() as u64, total, "no seq duplicated or lost");
    assert_exact_seqs(&all, total);
    assert_eq!(
        &all[..announced.len()],
        &announced[..],
        "stored points kept"
    );
    assert!(
        !dir.join("events.quarantine.jsonl").exists(),
        "the torn tail was cut, not set aside"
    );
    assert!(!dir.join("run.json.tmp").exists());
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        (run["state"].as_str(), run["done"].as_u64()),
        (Some("finished"), Some(total))
    );
    drop(c);
    drop(bridge);
}

/// The references are kept when `run.json` cannot take them: the scan
/// pauses, and the resume stores them and measures the points with them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_while_storing_the_references_pauses_and_resume_keeps_them() {
    let Some(disk) = Tmpfs::mount(1024) else {
        return;
    };
    let bridge = spawn_bridge(&disk.dir);
    let mut c = operator(bridge.addr).await;
    // 40 (λ, analyzer) pairs: the references take long enough to fill the
    // disk while they are measured.
    let lambdas: Vec<f64> = (0..20).map(|i| 1300.0 + 10.0 * i as f64).collect();
    let plan = plan(2, &lambdas);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let started = std::time::Instant::now();
    let filler = disk.dir.join("filler");
    let _ = fill(&filler);
    eprintln!("disk full {:?} after the start", started.elapsed());
    let (e, seen) = c
        .until(|e| matches!(e, Event::Scan { scan } if scan.state != ScanState::Running))
        .await;
    let Event::Scan { scan: s } = e else {
        unreachable!()
    };
    eprintln!("paused {:?} after the start", started.elapsed());
    let reason = s.reason.clone().unwrap_or_default();
    assert_eq!(s.state, ScanState::Paused, "{reason}");
    assert!(
        reason.contains("cannot store the references in run.json") && reason.contains("free space"),
        "{reason}"
    );
    assert!(points_of(&seen).is_empty());
    std::fs::remove_file(&filler).unwrap();
    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (f, _) = c.until_state(ScanState::Finished).await;
    assert_eq!(f.done, total);
    let dir = disk.dir.join(&id);
    assert_exact_seqs(&file_points(&dir), total);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    let refs = run["references"].as_array().unwrap();
    assert_eq!(refs.len(), 40, "every pair's reference stored");
    for p in file_points(&dir) {
        let r = refs
            .iter()
            .find(|r| {
                r["lambda_nm"] == p.lambda_nm
                    && r["polarization"] == serde_json::to_value(p.polarization).unwrap()
            })
            .unwrap();
        assert_eq!(
            (r["l_o"].as_f64(), r["l_dark"].as_f64()),
            (Some(p.reference), Some(p.dark))
        );
    }
    drop(c);
    drop(bridge);
}

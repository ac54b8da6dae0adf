//! Broadcast of events to every connected client.
//!
//! One tokio broadcast channel of pre-encoded frames: the scan encodes an
//! event once and never waits for a client. A client that falls more than
//! the channel's capacity behind gets `RecvError::Lagged`; its connection
//! then sends it a `resync` event naming the first point it has not been
//! sent ([`Forwarder`]), plus the current scan, control and status, so a
//! slow viewer never has a silent gap.

use specula_protocol::{Event, ServerMessage, encode};
use std::collections::HashMap;
use std::sync::Arc;
use tokio::sync::broadcast;

/// One encoded event, with the point it carries (for resync bookkeeping).
#[derive(Debug)]
pub struct Frame {
    pub text: String,
    /// `(scan_id, seq)` when the event is a point.
    pub point: Option<(String, u64)>,
    /// The scan this event is about, if any.
    pub scan_id: Option<String>,
}

/// The event hub.
#[derive(Clone, Debug)]
pub struct Hub {
    tx: broadcast::Sender<Arc<Frame>>,
}

impl Hub {
    /// A hub whose clients may fall `capacity` events behind before a resync.
    pub fn new(capacity: usize) -> Hub {
        let (tx, _) = broadcast::channel(capacity.max(1));
        Hub { tx }
    }

    /// Broadcasts `event` (nobody listening is fine).
    pub fn send(&self, event: Event) {
        let point = match &event {
            Event::Point { scan_id, point } => Some((scan_id.clone(), point.seq)),
            _ => None,
        };
        let scan_id = match &event {
            Event::Point { scan_id, .. }
            | Event::Progress { scan_id, .. }
            | Event::Resync { scan_id, .. } => Some(scan_id.clone()),
            Event::Scan { scan } => Some(scan.scan_id.clone()),
            _ => None,
        };
        let text = encode(&ServerMessage::event(event));
        let _ = self.tx.send(Arc::new(Frame {
            text,
            point,
            scan_id,
        }));
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Frame>> {
        self.tx.subscribe()
    }

    /// How many clients are subscribed.
    pub fn receivers(&self) -> usize {
        self.tx.receiver_count()
    }
}

/// The scan engine's events go to every client.
impl specula_scan::EventSink for Hub {
    fn send(&self, event: Event) {
        Hub::send(self, event);
    }
}

/// Per-connection bookkeeping of which points were sent, to compute the
/// `from_seq` of a resync after a lag.
#[derive(Debug, Default)]
pub struct Forwarder {
    /// Per scan: the seq after the last point sent to this client.
    next: HashMap<String, u64>,
    /// The scan that was active when the client subscribed, and its point
    /// count then: points below it were never promised as events.
    baseline: Option<(String, u64)>,
    /// The last scan this client was sent anything about.
    last_scan: Option<String>,
}

impl Forwarder {
    /// Bookkeeping for a client that subscribed while `active` (id, done)
    /// was the current scan.
    pub fn new(active: Option<(String, u64)>) -> Forwarder {
        Forwarder {
            last_scan: active.as_ref().map(|a| a.0.clone()),
            baseline: active,
            next: HashMap::new(),
        }
    }

    /// Records a frame that was sent.
    pub fn sent(&mut self, frame: &Frame) {
        if let Some((id, seq)) = &frame.point {
            let n = self.next.entry(id.clone()).or_insert(0);
            *n = (*n).max(seq + 1);
        }
        if let Some(id) = &frame.scan_id {
            if self.last_scan.as_deref() != Some(id) {
                self.last_scan = Some(id.clone());
            }
        }
    }

    /// The first seq of `scan_id` this client has not been sent.
    pub fn from_seq(&self, scan_id: &str) -> u64 {
        if let Some(n) = self.next.get(scan_id) {
            return *n;
        }
        match &self.baseline {
            Some((id, done)) if id == scan_id => *done,
            _ => 0,
        }
    }

    /// The resync events after a lag: one for the last scan this client
    /// heard of and one for `current` (the engine's latest scan), if they
    /// differ.
    pub fn resyncs(&self, current: Option<&str>) -> Vec<Event> {
        let mut ids: Vec<&str> = Vec::new();
        for id in [self.last_scan.as_deref(), current].into_iter().flatten() {
            if !ids.contains(&id) {
                ids.push(id);
            }
        }
        ids.into_iter()
            .map(|id| Event::Resync {
                scan_id: id.to_string(),
                from_seq: self.from_seq(id),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use specula_protocol::{Polarization, ScanPoint};
    use tokio::sync::broadcast::error::RecvError;

    fn point(seq: u64) -> Event {
        Event::Point {
            scan_id: "s1".into(),
            point: ScanPoint {
                seq,
                theta_i_deg: 30.0,
                phi_i_deg: 0.0,
                theta_r_deg: seq as f64,
                phi_r_deg: 180.0,
                lambda_nm: 1550.0,
                polarization: Polarization::S,
                repeat: 0,
                signal: 1.0,
                dark: 0.0,
                reference: 2.0,
                brdf: 0.5,
            },
        }
    }

    #[tokio::test]
    async fn a_lagging_client_is_told_the_first_point_it_missed() {
        let hub = Hub::new(4);
        let mut rx = hub.subscribe();
        let mut fwd = Forwarder::new(None);
        hub.send(point(0));
        hub.send(point(1));
        for _ in 0..2 {
            let f = rx.recv().await.unwrap();
            fwd.sent(&f);
        }
        // 10 more while the client is not reading: it lags.
        for seq in 2..12 {
            hub.send(point(seq));
        }
        match rx.recv().await {
            Err(RecvError::Lagged(n)) => assert_eq!(n, 6),
            other => panic!("expected a lag, got {other:?}"),
        }
        assert_eq!(
            fwd.resyncs(Some("s1")),
            vec![Event::Resync {
                scan_id: "s1".into(),
                from_seq: 2
            }]
        );
        // What is still queued is the tail 8..12.
        let f = rx.recv().await.unwrap();
        assert_eq!(f.point, Some(("s1".into(), 8)));
    }

    #[test]
    fn the_baseline_applies_to_the_scan_active_at_subscription() {
        let fwd = Forwarder::new(Some(("old".into(), 40)));
        assert_eq!(fwd.from_seq("old"), 40);
        assert_eq!(fwd.from_seq("new"), 0);
        assert_eq!(
            fwd.resyncs(Some("new")),
            vec![
                Event::Resync {
                    scan_id: "old".into(),
                    from_seq: 40
                },
                Event::Resync {
                    scan_id: "new".into(),
                    from_seq: 0
                }
            ]
        );
    }
}

//! 20 viewers and 1 controller on a fast scan with a small event buffer:
//! each viewer ends up with every seq exactly once, from events plus the
//! get_points refetches that `resync` events ask for — never a silent gap.

mod common;

use common::*;
use specula_protocol::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_viewers_get_every_point_with_zero_gaps() {
    let b = start(Options {
        anonymous_viewers: true,
        event_capacity: 8,
        tiny_send_buffers: true,
        ..Options::default()
    })
    .await;
    // Viewers 0 and 1 stop reading until the scan is over: their queues
    // overflow and they must be sent resyncs.
    let (over_tx, over_rx) = tokio::sync::watch::channel(false);
    let plan = plan(45, &[1300.0, 1400.0, 1550.0]);
    let total = plan.count();
    let mut viewers = Vec::new();
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::channel::<()>(20);
    for i in 0..20u64 {
        let addr = b.addr;
        let ready = ready_tx.clone();
        let mut over = over_rx.clone();
        viewers.push(tokio::spawn(async move {
            let stalled = i < 2;
            let mut v = if stalled {
                connect_tiny(addr).await
            } else {
                connect(addr).await
            };
            v.hello(None).await;
            ready.send(()).await.unwrap();
            if stalled {
                over.wait_for(|o| *o).await.unwrap();
            }
            let mut from_events: Vec<u64> = Vec::new();
            let mut fetched: Vec<ScanPoint> = Vec::new();
            let mut resyncs = 0;
            let scan_id = loop {
                match v.event().await {
                    Event::Point { point, .. } => {
                        from_events.push(point.seq);
                        // Some viewers are slow readers.
                        if i % 3 == 0 {
                            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
                        }
                    }
                    Event::Resync { scan_id, from_seq } => {
                        resyncs += 1;
                        let mut from = from_seq;
                        loop {
                            match v
                                .ok(Command::GetPoints {
                                    scan_id: scan_id.clone(),
                                    from_seq: from,
                                    limit: Some(50),
                                })
                                .await
                            {
                                Reply::Points {
                                    points,
                                    next_seq,
                                    more,
                                    ..
                                } => {
                                    fetched.extend(points);
                                    from = next_seq;
                                    if !more {
                                        break;
                                    }
                                }
                                r => panic!("{r:?}"),
                            }
                        }
                    }
                    Event::Scan { scan } if scan.state == ScanState::Finished => {
                        break scan.scan_id;
                    }
                    _ => {}
                }
            };
            (scan_id, from_events, fetched, resyncs)
        }));
    }
    drop(ready_tx);
    for _ in 0..20 {
        ready_rx.recv().await.unwrap();
    }
    let mut op = operator(b.addr).await;
    let id = start_scan(&mut op, plan).await;
    let (_, op_events) = op.until_state(ScanState::Finished).await;
    over_tx.send(true).unwrap();
    let file = file_points(&b.data.path().join("scans").join(&id));
    assert_exact_seqs(&file, total);
    let mut total_resyncs = 0;
    for (k, v) in viewers.into_iter().enumerate() {
        let (scan_id, from_events, fetched, resyncs) = v.await.unwrap();
        if k < 2 {
            assert!(
                resyncs >= 1,
                "a viewer that stopped reading must be told to resync"
            );
        }
        total_resyncs += resyncs;
        assert_eq!(scan_id, id);
        assert!(
            from_events.windows(2).all(|w| w[0] < w[1]),
            "events never repeat or reorder a seq"
        );
        for p in &fetched {
            assert_eq!(
                &file[p.seq as usize], p,
                "refetched points equal the stored ones"
            );
        }
        let mut all: Vec<u64> = from_events.clone();
        all.extend(fetched.iter().map(|p| p.seq));
        all.sort_unstable();
        all.dedup();
        assert_eq!(
            all,
            (0..total).collect::<Vec<_>>(),
            "every seq, no gap (resyncs: {resyncs})"
        );
        if resyncs == 0 {
            assert_eq!(from_events.len() as u64, total);
        }
    }
    // The controller (a fast reader) may lag too; its events are gap-free or
    // it was told to resync.
    let op_points = points_of(&op_events);
    let resynced = op_events.iter().any(|e| matches!(e, Event::Resync { .. }));
    assert!(resynced || op_points.len() as u64 == total);
    eprintln!("20 viewers: {total_resyncs} resyncs in all");
}

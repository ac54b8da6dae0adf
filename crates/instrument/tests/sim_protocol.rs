//! The simulator's SCPI dialect, spoken directly over its pty with a plain serial port (no
//! driver): what docs/instrument-protocol.md promises.

use specula_instrument::{SimConfig, spawn_simulator};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_serial::{SerialPortBuilderExt, SerialStream};

struct Term {
    port: SerialStream,
    buf: Vec<u8>,
}

impl Term {
    async fn open(path: &str) -> Term {
        let port = tokio_serial::new(path, 115200).open_native_async().unwrap();
        Term {
            port,
            buf: Vec::new(),
        }
    }

    async fn send(&mut self, line: &str) {
        self.port
            .write_all(format!("{line}\n").as_bytes())
            .await
            .unwrap();
    }

    async fn line(&mut self) -> Option<String> {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
        loop {
            if let Some(i) = self.buf.iter().position(|b| *b == b'\n') {
                let l: Vec<u8> = self.buf.drain(..=i).collect();
                return Some(String::from_utf8_lossy(&l).trim().to_string());
            }
            let mut tmp = [0u8; 256];
            match tokio::time::timeout_at(deadline, self.port.read(&mut tmp)).await {
                Ok(Ok(n)) if n > 0 => self.buf.extend_from_slice(&tmp[..n]),
                _ => return None,
            }
        }
    }

    async fn query(&mut self, line: &str) -> String {
        self.send(line).await;
        self.line()
            .await
            .unwrap_or_else(|| panic!("no reply to {line}"))
    }

    async fn silent(&mut self, line: &str) {
        self.send(line).await;
        let mut tmp = [0u8; 64];
        let r = tokio::time::timeout(Duration::from_millis(150), self.port.read(&mut tmp)).await;
        assert!(r.is_err(), "{line} must not answer");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scpi_dialect_as_documented() {
    let sim = spawn_simulator(SimConfig::exact().fast(100.0))
        .await
        .unwrap();
    let mut t = Term::open(&sim.path()).await;
    let idn = t.query("*IDN?").await;
    assert!(idn.starts_with("Specula,specula-sim,SIM-0001,"), "{idn}");
    assert_eq!(t.query("SYST:ERR?").await, "0,\"No error\"");
    t.silent("MOVE:THETAR 30").await;
    assert_eq!(t.query("*OPC?").await, "1");
    assert_eq!(t.query("POS:THETAR?").await, "30.000000");
    assert_eq!(t.query("MOVE:THETAR?").await, "30.000000");
    assert_eq!(t.query("MOVE:BUSY?").await, "0");
    assert_eq!(t.query("LIM:PHIR?").await, "-360.000,360.000");
    t.silent("wav 1200.5").await; // case-insensitive headers
    assert_eq!(t.query("*OPC?").await, "1");
    assert_eq!(t.query("WAV?").await, "1200.5000");
    t.silent("ANA S").await;
    assert_eq!(t.query("ANA?").await, "S");
    t.silent("SHUT OPEN").await;
    assert_eq!(t.query("SHUT?").await, "OPEN");
    t.silent("DET:INT 2.5").await;
    t.silent("DET:AVER 3").await;
    assert_eq!(t.query("DET:INT?").await, "2.5");
    assert_eq!(t.query("DET:AVER?").await, "3");
    let v: f64 = t.query("READ?").await.parse().unwrap();
    assert!(v > 0.0);
    assert_eq!(t.query("SYST:ERR?").await, "0,\"No error\"");

    // Errors go to the queue, oldest first; failing queries do not answer.
    t.silent("MOVE:THETAR 91").await;
    t.silent("WAV abc").await;
    t.silent("ANA Q").await;
    t.silent("FOO:BAR").await;
    t.silent("WAV").await;
    t.silent("POS:NOPE?").await;
    t.silent("*IDN? 3").await;
    assert_eq!(t.query("SYST:ERR?").await, "-222,\"Data out of range\"");
    assert_eq!(t.query("SYST:ERR?").await, "-104,\"Data type error\"");
    assert_eq!(
        t.query("SYST:ERR?").await,
        "-224,\"Illegal parameter value\""
    );
    assert_eq!(t.query("SYST:ERR?").await, "-113,\"Undefined header\"");
    assert_eq!(t.query("SYST:ERR?").await, "-109,\"Missing parameter\"");
    assert_eq!(t.query("SYST:ERR?").await, "-113,\"Undefined header\"");
    assert_eq!(t.query("SYST:ERR?").await, "-108,\"Parameter not allowed\"");
    assert_eq!(t.query("SYST:ERR?").await, "0,\"No error\"");
    t.silent("MOVE:THETAR 91").await;
    t.silent("*CLS").await;
    assert_eq!(t.query("SYST:ERR?").await, "0,\"No error\"");

    // Simulator commands.
    t.silent("SIM:SAMPLE 1").await;
    assert_eq!(t.query("SIM:SAMPLE?").await, "1");
    t.silent("SIM:FAULT ERROR -300 COUNT 1").await;
    assert_eq!(t.query("SIM:FAULT?").await, "ERROR -300");
    t.silent("ANA P").await; // fails with the injected error
    assert_eq!(t.query("ANA?").await, "S");
    assert_eq!(t.query("SYST:ERR?").await, "-300,\"Device-specific error\"");
    t.silent("SIM:FAULT BOGUS").await;
    assert_eq!(
        t.query("SYST:ERR?").await,
        "-224,\"Illegal parameter value\""
    );
    t.silent("*RST").await;
    assert_eq!(t.query("SHUT?").await, "CLOSE");
    assert_eq!(t.query("ANA?").await, "NONE");
    assert_eq!(
        t.query("POS:THETAR?").await,
        "30.000000",
        "*RST does not move"
    );
    sim.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_grbl_dialect_as_documented() {
    let sim = spawn_simulator(SimConfig {
        ports: vec![specula_instrument::Dialect::Grbl],
        ..SimConfig::exact().fast(100.0)
    })
    .await
    .unwrap();
    let mut t = Term::open(&sim.path()).await;
    assert_eq!(t.query("G0 X10 Z-5.5").await, "ok");
    t.port.write_all(b"?").await.unwrap();
    let s = t.line().await.unwrap();
    assert!(s.starts_with('<') && s.contains("MPos:"), "{s}");
    assert_eq!(t.query("G4 P0").await, "ok");
    t.port.write_all(b"?").await.unwrap();
    assert_eq!(
        t.line().await.unwrap(),
        "<Idle|MPos:10.000,0.000,-5.500,0.000|FS:0,0>"
    );
    assert_eq!(t.query("G91 X1").await, "ok");
    assert_eq!(t.query("G4 P0").await, "ok");
    assert_eq!(t.query("G90").await, "ok");
    assert_eq!(sim.true_positions()[0], 11.0);
    assert_eq!(t.query("G5").await, "error:20");
    assert_eq!(t.query("$Q").await, "error:3");
    assert_eq!(t.query("1X").await, "error:1");
    assert_eq!(t.query("G0 X95").await, "ALARM:2");
    assert_eq!(t.query("G0 X1").await, "error:9");
    assert_eq!(t.query("$X").await, "[MSG:Caution: Unlocked]");
    assert_eq!(t.line().await.unwrap(), "ok");
    assert_eq!(t.query("$I").await, "[VER:1.1h.20190825:specula-sim]");
    assert_eq!(t.line().await.unwrap(), "[OPT:V,15,128]");
    assert_eq!(t.line().await.unwrap(), "ok");
    assert_eq!(t.query("$H").await, "ok");
    assert_eq!(sim.true_positions(), [0.0; 4]);
}

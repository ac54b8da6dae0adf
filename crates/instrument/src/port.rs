//! One open serial port and the exchange of one command with its reply.
//!
//! # Cancellation safety and stale replies
//!
//! An exchange is: (1) discard anything buffered, (2) write the command, (3) read lines until
//! the reply parser decides. The port is marked *dirty* from the moment a command is written
//! until its reply has been read completely. A dirty port — the previous exchange timed out,
//! got garbage, or its future was dropped half way — is *resynchronized* before the next
//! command: if the unfinished exchange was cut off before its deadline (a dropped future),
//! input is discarded until one complete line (its late reply) has been seen or that deadline
//! has passed — counting what the exchange had read and what already waits in the input
//! queue, which is read, not flushed (else the reply that came just before the cut would be
//! waited for until the deadline); then input is discarded until the line has been quiet for
//! the port's `resync_quiet_ms`. A clean port
//! just flushes the OS input queue (`tcflush`). So a cancelled `read_detector` can never leave
//! half a reading that the next command would take for its own reply. The one residual risk,
//! inherent to protocols without sequence numbers, is a device that answers *after* the
//! resync window; the reply patterns catch most of these (a late reply of another shape is
//! `Garbled` and retried).

use crate::error::{DeviceError, escape_reply};
use crate::profile::{FlowControl, Parity, PortSpec};
use crate::reply::{LineBuffer, Matcher, ReplyState, Verdict};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::Instant;
use tokio_serial::{SerialPort, SerialPortBuilderExt, SerialStream};

/// True for the I/O errors that mean "the device is gone".
pub(crate) fn is_disconnect(e: &std::io::Error) -> bool {
    use std::io::ErrorKind as K;
    if matches!(
        e.kind(),
        K::BrokenPipe | K::UnexpectedEof | K::NotConnected | K::ConnectionReset | K::NotFound
    ) {
        return true;
    }
    // EIO, ENXIO, EBADF, ENODEV, ENOENT (Linux numbering, also right on the BSDs for these).
    matches!(e.raw_os_error(), Some(5 | 6 | 9 | 19 | 2))
}

/// An open port (or one whose device went away).
#[derive(Debug)]
pub(crate) struct Port {
    pub name: String,
    pub spec: PortSpec,
    pub path: String,
    stream: Option<SerialStream>,
    lines: LineBuffer,
    dirty: bool,
    /// The deadline of an exchange that was cut off while its reply was outstanding.
    pending_until: Option<Instant>,
}

/// What the exchange waits for.
pub(crate) struct Exchange<'a> {
    pub device: &'a str,
    pub op: &'a str,
    pub text: &'a str,
    pub terminator: &'a str,
    pub matcher: Matcher<'a>,
    pub timeout: Duration,
}

/// The outcome of an exchange other than success.
pub(crate) enum ExchangeError {
    Timeout,
    Garbled(String),
    Device {
        code: i64,
        message: String,
        line: String,
    },
    Other(DeviceError),
}

impl Port {
    /// Open `path` with the port's settings.
    pub async fn open(name: &str, spec: &PortSpec, path: &str) -> Result<Port, DeviceError> {
        let mut port = Port {
            name: name.to_string(),
            spec: spec.clone(),
            path: path.to_string(),
            stream: None,
            lines: match spec.binary {
                Some(f) => LineBuffer::frames(f),
                None => LineBuffer::new(spec.read_terminator.as_bytes()),
            },
            dirty: false,
            pending_until: None,
        };
        port.reopen().await?;
        Ok(port)
    }

    /// (Re)open the device path: drop the old stream, open, wait `open_delay_ms`, flush.
    pub async fn reopen(&mut self) -> Result<(), DeviceError> {
        self.stream = None;
        self.lines.clear();
        self.dirty = false;
        self.pending_until = None;
        let s = &self.spec;
        let builder = tokio_serial::new(self.path.as_str(), s.baud)
            .data_bits(match s.data_bits {
                5 => tokio_serial::DataBits::Five,
                6 => tokio_serial::DataBits::Six,
                7 => tokio_serial::DataBits::Seven,
                _ => tokio_serial::DataBits::Eight,
            })
            .parity(match s.parity {
                Parity::None => tokio_serial::Parity::None,
                Parity::Odd => tokio_serial::Parity::Odd,
                Parity::Even => tokio_serial::Parity::Even,
            })
            .stop_bits(if s.stop_bits == 2 {
                tokio_serial::StopBits::Two
            } else {
                tokio_serial::StopBits::One
            })
            .flow_control(match s.flow_control {
                FlowControl::None => tokio_serial::FlowControl::None,
                FlowControl::Software => tokio_serial::FlowControl::Software,
                FlowControl::Hardware => tokio_serial::FlowControl::Hardware,
            })
            .timeout(Duration::from_millis(100));
        let stream = builder.open_native_async().map_err(|e| DeviceError::Open {
            port: self.name.clone(),
            path: self.path.clone(),
            message: e.description.clone(),
        })?;
        if s.open_delay_ms > 0 {
            tokio::time::sleep(Duration::from_millis(s.open_delay_ms)).await;
        }
        // Whatever the device said before we were listening is not a reply to us.
        let _ = stream.clear(tokio_serial::ClearBuffer::All);
        self.stream = Some(stream);
        Ok(())
    }

    /// True while the port is open (not known to be disconnected).
    pub fn is_open(&self) -> bool {
        self.stream.is_some()
    }

    fn disconnected(&mut self, device: &str) -> DeviceError {
        self.stream = None;
        self.lines.clear();
        DeviceError::Disconnected {
            device: device.to_string(),
        }
    }

    fn io_error(&mut self, device: &str, e: std::io::Error) -> DeviceError {
        if is_disconnect(&e) {
            self.disconnected(device)
        } else {
            DeviceError::Io(e)
        }
    }

    /// Drop stale input (see the module documentation).
    async fn prepare(&mut self, device: &str) -> Result<(), DeviceError> {
        let quiet = Duration::from_millis(self.spec.resync_quiet_ms.max(1));
        // What the unfinished exchange had read of its reply.
        let mut probe = self.lines.empty_like();
        probe.push(self.lines.pending_bytes());
        self.lines.clear();
        let mut outstanding = self
            .pending_until
            .filter(|d| self.dirty && *d > Instant::now());
        let Some(stream) = self.stream.as_mut() else {
            return Err(self.disconnected(device));
        };
        // A late reply may already wait in the input queue: it is read below, not
        // flushed (else the resynchronization would wait out the deadline for it).
        if outstanding.is_none()
            && let Err(e) = stream.clear(tokio_serial::ClearBuffer::Input)
        {
            // tcflush fails only on a port that is gone (EIO after a hang-up, EBADF) or
            // not a terminal at all; serialport's error loses the errno, so all mean gone.
            tracing::debug!(port = %self.name, error = %e, "flush failed");
            return Err(self.disconnected(device));
        }
        if self.dirty {
            // An exchange was left unfinished. If its reply may still be on its way (it was
            // cancelled before its deadline), wait for one complete line or that deadline;
            // then wait for the line to be quiet.
            if probe.next_line().is_some() {
                outstanding = None;
            }
            let mut tmp = [0u8; 512];
            let mut windows = 0;
            loop {
                let quiet_end = Instant::now() + quiet;
                let until = match outstanding {
                    Some(d) if d > quiet_end => d,
                    _ => quiet_end,
                };
                match tokio::time::timeout_at(until, stream.read(&mut tmp)).await {
                    Err(_) => break, // quiet (and nothing outstanding any more)
                    Ok(Ok(0)) => return Err(self.disconnected(device)),
                    Ok(Ok(n)) => {
                        // One complete line (frame) is the late reply.
                        probe.push(&tmp[..n]);
                        if probe.next_line().is_some() {
                            outstanding = None;
                        }
                        if probe.overflowed() {
                            probe.clear();
                        }
                        windows += 1;
                        if windows > 64 {
                            // A device that does not stop talking: drop what is queued.
                            let _ = stream.clear(tokio_serial::ClearBuffer::Input);
                            break;
                        }
                    }
                    Ok(Err(e)) => return Err(self.io_error(device, e)),
                }
            }
            self.dirty = false;
            self.pending_until = None;
        }
        Ok(())
    }

    /// Send raw text (no reply expected) — used for `on_open` commands.
    pub async fn send_raw(&mut self, device: &str, text: &str) -> Result<(), DeviceError> {
        let term = self.spec.write_terminator.clone();
        let ex = Exchange {
            device,
            op: "on_open",
            text,
            terminator: &term,
            matcher: Matcher::default(),
            timeout: Duration::from_secs(2),
        };
        self.exchange(&ex).await.map(|_| ()).map_err(|e| match e {
            ExchangeError::Other(e) => e,
            ExchangeError::Timeout => DeviceError::Timeout {
                device: device.to_string(),
                op: "on_open".into(),
                after_ms: 2000,
            },
            ExchangeError::Garbled(r) => DeviceError::Garbled {
                device: device.to_string(),
                op: "on_open".into(),
                reply: r,
            },
            ExchangeError::Device {
                code,
                message,
                line,
            } => DeviceError::Device {
                device: device.to_string(),
                op: "on_open".into(),
                code,
                message: if message.is_empty() { line } else { message },
            },
        })
    }

    /// Send `text` (with the port's write terminator) and collect reply lines until one
    /// matches `until` (returned last) — for consoles and tests. `until = None`: send only.
    pub async fn raw(
        &mut self,
        text: &str,
        until: Option<&regex::Regex>,
        timeout: Duration,
    ) -> Result<Vec<String>, DeviceError> {
        let name = self.name.clone();
        self.prepare(&name).await?;
        let Some(stream) = self.stream.as_mut() else {
            return Err(self.disconnected(&name));
        };
        let bytes = self
            .spec
            .encode(text, &self.spec.write_terminator)
            .map_err(|m| DeviceError::Garbled {
                device: name.clone(),
                op: "raw".into(),
                reply: m,
            })?;
        self.dirty = true;
        let write = async {
            stream.write_all(&bytes).await?;
            stream.flush().await
        };
        match tokio::time::timeout(timeout, write).await {
            Err(_) => {
                return Err(DeviceError::Timeout {
                    device: name,
                    op: "raw".into(),
                    after_ms: timeout.as_millis() as u64,
                });
            }
            Ok(Err(e)) => return Err(self.io_error(&name, e)),
            Ok(Ok(())) => {}
        }
        let Some(until) = until else {
            self.dirty = false;
            return Ok(Vec::new());
        };
        let deadline = Instant::now() + timeout;
        self.pending_until = Some(deadline);
        let mut out = Vec::new();
        let mut tmp = [0u8; 512];
        loop {
            while let Some(line) = self.lines.next_line() {
                let line = crate::reply::decode_line(&line);
                if line.is_empty() {
                    continue;
                }
                let done = until.is_match(&line);
                out.push(line);
                if done {
                    self.dirty = false;
                    self.pending_until = None;
                    return Ok(out);
                }
                if out.len() > 1000 {
                    return Err(DeviceError::Garbled {
                        device: name,
                        op: "raw".into(),
                        reply: "more than 1000 lines".into(),
                    });
                }
            }
            if self.lines.overflowed() {
                let shown = escape_reply(self.lines.pending_bytes());
                self.lines.clear();
                return Err(DeviceError::Garbled {
                    device: name,
                    op: "raw".into(),
                    reply: shown,
                });
            }
            let Some(stream) = self.stream.as_mut() else {
                return Err(self.disconnected(&name));
            };
            match tokio::time::timeout_at(deadline, stream.read(&mut tmp)).await {
                Err(_) => {
                    return Err(DeviceError::Timeout {
                        device: name,
                        op: "raw".into(),
                        after_ms: timeout.as_millis() as u64,
                    });
                }
                Ok(Ok(0)) => return Err(self.disconnected(&name)),
                Ok(Ok(n)) => self.lines.push(&tmp[..n]),
                Ok(Err(e)) => return Err(self.io_error(&name, e)),
            }
        }
    }

    /// Write `text` at once — a stop — without the resynchronization an exchange starts
    /// with (that may wait for a cancelled exchange's late reply and then for the line to be
    /// quiet) and without reading its reply. The port is left dirty, outstanding until
    /// `reply_within` from now if the stop is answered (or the cancelled exchange's
    /// deadline, if later), so the next
    /// exchange first discards the late reply of the cancelled one and the stop's own answer
    /// (see the module documentation). `reply_within`: `None` for a stop that is not
    /// answered (the next exchange then waits only for the line to be quiet).
    pub async fn urgent(
        &mut self,
        device: &str,
        text: &str,
        terminator: &str,
        reply_within: Option<Duration>,
    ) -> Result<(), DeviceError> {
        let bytes = self
            .spec
            .encode(text, terminator)
            .map_err(|m| DeviceError::Unsupported {
                device: device.to_string(),
                op: format!("stop: {m}"),
            })?;
        let Some(stream) = self.stream.as_mut() else {
            return Err(self.disconnected(device));
        };
        self.dirty = true;
        if let Some(within) = reply_within {
            let until = Instant::now() + within;
            self.pending_until = Some(self.pending_until.map_or(until, |d| d.max(until)));
        }
        tracing::trace!(port = %self.name, device, command = %text, "send (stop)");
        let write = async {
            stream.write_all(&bytes).await?;
            stream.flush().await
        };
        match tokio::time::timeout(Duration::from_secs(2), write).await {
            Err(_) => Err(DeviceError::Timeout {
                device: device.to_string(),
                op: "stop".into(),
                after_ms: 2000,
            }),
            Ok(Err(e)) => Err(self.io_error(device, e)),
            Ok(Ok(())) => Ok(()),
        }
    }

    /// One command and its reply.
    pub async fn exchange(&mut self, ex: &Exchange<'_>) -> Result<Option<String>, ExchangeError> {
        self.prepare(ex.device)
            .await
            .map_err(ExchangeError::Other)?;
        let Some(stream) = self.stream.as_mut() else {
            return Err(ExchangeError::Other(self.disconnected(ex.device)));
        };
        let bytes = self.spec.encode(ex.text, ex.terminator).map_err(|m| {
            ExchangeError::Other(DeviceError::Unsupported {
                device: ex.device.to_string(),
                op: format!("{}: {m}", ex.op),
            })
        })?;
        self.dirty = true;
        tracing::trace!(port = %self.name, device = ex.device, op = ex.op, command = %ex.text, "send");
        let write = async {
            stream.write_all(&bytes).await?;
            stream.flush().await
        };
        match tokio::time::timeout(ex.timeout, write).await {
            Err(_) => return Err(ExchangeError::Timeout),
            Ok(Err(e)) => return Err(ExchangeError::Other(self.io_error(ex.device, e))),
            Ok(Ok(())) => {}
        }
        // A device that echoes (`echo = true`) sends the command line back first.
        let mut echo_pending = self.spec.echo;
        if !ex.matcher.expects_reply() && !echo_pending {
            self.dirty = false;
            return Ok(None);
        }
        let deadline = Instant::now() + ex.timeout;
        self.pending_until = Some(deadline);
        let mut state = ReplyState::new();
        let mut tmp = [0u8; 512];
        loop {
            while let Some(line) = self.lines.next_line() {
                if echo_pending {
                    let text = crate::reply::decode_line(&line);
                    if text.is_empty() {
                        continue;
                    }
                    if text != ex.text.trim() {
                        return Err(ExchangeError::Garbled(format!(
                            "{} (expected the echo of \"{}\")",
                            escape_reply(&line),
                            ex.text
                        )));
                    }
                    echo_pending = false;
                    if !ex.matcher.expects_reply() {
                        self.dirty = false;
                        self.pending_until = None;
                        return Ok(None);
                    }
                    continue;
                }
                match state.on_line(&ex.matcher, &line) {
                    Verdict::NeedMore => {}
                    Verdict::Done(reply) => {
                        self.dirty = false;
                        self.pending_until = None;
                        tracing::trace!(port = %self.name, reply = ?reply, "reply");
                        return Ok(reply);
                    }
                    Verdict::Error {
                        code,
                        message,
                        line,
                    } => {
                        // A complete error line: the exchange is over and the port in sync.
                        self.dirty = false;
                        self.pending_until = None;
                        return Err(ExchangeError::Device {
                            code,
                            message,
                            line,
                        });
                    }
                    Verdict::Garbled(_) => {
                        return Err(ExchangeError::Garbled(escape_reply(&line)));
                    }
                }
            }
            if self.lines.overflowed() {
                let shown = escape_reply(self.lines.pending_bytes());
                self.lines.clear();
                return Err(ExchangeError::Garbled(shown));
            }
            let Some(stream) = self.stream.as_mut() else {
                return Err(ExchangeError::Other(self.disconnected(ex.device)));
            };
            match tokio::time::timeout_at(deadline, stream.read(&mut tmp)).await {
                Err(_) => return Err(ExchangeError::Timeout),
                Ok(Ok(0)) => return Err(ExchangeError::Other(self.disconnected(ex.device))),
                Ok(Ok(n)) => self.lines.push(&tmp[..n]),
                Ok(Err(e)) => return Err(ExchangeError::Other(self.io_error(ex.device, e))),
            }
        }
    }
}

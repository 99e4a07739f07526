//! Telemetry and bus logs written off the control thread.
//!
//! The control loop must never block on a disk, so records go through a **bounded** queue
//! to a writer thread. When the queue is full the record is dropped and counted — never
//! silently: [`Recorder::finish`] returns the counts and the run reports them. The writer
//! flushes on every exit path: an explicit `finish`, and `Drop` (which also runs while a
//! panic unwinds the control thread).
//!
//! Lines travel in batches of [`BATCH_LINES`]: one queue message (and at most one wake-up
//! of the writer) per batch, not per line. Per line, a lock-step demo spent most of its
//! wall time in futex wake-ups between the control thread and the writers (41 514 futex
//! calls, 0.68 s of a 1.0 s run). A batch still being filled is sent by `flush` and
//! `finish` (so by `Drop` too): what a crash that unwinds can lose is nothing; what a
//! SIGKILL can lose is at most one batch per file, as it could lose the queue before.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;

/// A telemetry or log file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct RecordError {
    /// The file.
    pub path: PathBuf,
    /// What the operating system said.
    #[source]
    pub source: io::Error,
}

/// What a recorder did over its life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordStats {
    /// Lines written.
    pub written: u64,
    /// Lines dropped because the queue was full.
    pub dropped: u64,
}

/// Lines per queue message.
pub const BATCH_LINES: usize = 256;

enum Msg {
    /// Newline-terminated lines, and how many.
    Lines(String, u64),
    Flush,
}

/// A line-oriented file written by a background thread.
pub struct Recorder {
    path: PathBuf,
    tx: Option<SyncSender<Msg>>,
    writer: Option<JoinHandle<Result<u64, io::Error>>>,
    // The batch being filled, and its line count.
    batch: String,
    batch_lines: u64,
    dropped: u64,
    result: Option<Result<RecordStats, RecordError>>,
}

impl Recorder {
    /// Create (truncate) `path`, write `header` lines if any, and start the writer with a
    /// queue of `capacity` lines (rounded up to whole batches).
    pub fn create(path: &Path, header: &[String], capacity: usize) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError {
            path: path.to_path_buf(),
            source,
        })?;
        let mut out = BufWriter::new(file);
        for line in header {
            writeln!(out, "{line}").map_err(|source| RecordError {
                path: path.to_path_buf(),
                source,
            })?;
        }
        let (tx, rx) = sync_channel::<Msg>(capacity.div_ceil(BATCH_LINES).max(1));
        let writer = std::thread::Builder::new()
            .name("tether-recorder".into())
            .spawn(move || -> Result<u64, io::Error> {
                let mut written = 0u64;
                for msg in rx {
                    match msg {
                        Msg::Lines(lines, n) => {
                            out.write_all(lines.as_bytes())?;
                            written += n;
                        }
                        Msg::Flush => out.flush()?,
                    }
                }
                out.flush()?;
                Ok(written)
            })
            .map_err(|source| RecordError {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Recorder {
            path: path.to_path_buf(),
            tx: Some(tx),
            writer: Some(writer),
            batch: String::new(),
            batch_lines: 0,
            dropped: 0,
            result: None,
        })
    }

    /// Queue one line (without its newline). Never blocks; a full queue drops the batch
    /// and counts its lines.
    pub fn record(&mut self, line: String) {
        self.record_with(|batch| batch.push_str(&line));
    }

    /// [`Self::record`] for a line that `write` appends to the batch itself (no `String`
    /// of its own): it must append exactly one line, without its newline.
    pub fn record_with(&mut self, write: impl FnOnce(&mut String)) {
        if self.tx.is_none() {
            self.dropped += 1;
            return;
        }
        let start = self.batch.len();
        write(&mut self.batch);
        if start == 0 {
            // The first line of a batch sizes it.
            let line = self.batch.len();
            self.batch.reserve(BATCH_LINES * (line + 1));
        }
        self.batch.push('\n');
        self.batch_lines += 1;
        if self.batch_lines >= BATCH_LINES as u64 {
            self.send_batch();
        }
    }

    fn send_batch(&mut self) {
        if self.batch_lines == 0 {
            return;
        }
        let lines = std::mem::take(&mut self.batch);
        let n = std::mem::take(&mut self.batch_lines);
        let sent = self
            .tx
            .as_ref()
            .is_some_and(|tx| match tx.try_send(Msg::Lines(lines, n)) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => false,
            });
        if !sent {
            self.dropped += n;
        }
    }

    /// Hand the writer what is batched and ask it to flush (e.g. at a phase boundary).
    /// Never blocks.
    pub fn flush(&mut self) {
        self.send_batch();
        if let Some(tx) = &self.tx {
            let _ = tx.try_send(Msg::Flush);
        }
    }

    /// Lines dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Close the queue, wait for the writer to write and flush everything, and return the
    /// counts (or the first write error).
    pub fn finish(&mut self) -> Result<RecordStats, RecordError> {
        if let Some(r) = &self.result {
            return clone_result(r, &self.path);
        }
        // The last batch may wait for room: the writer is draining, and nothing is lost.
        if let Some(tx) = &self.tx {
            let lines = std::mem::take(&mut self.batch);
            let n = std::mem::take(&mut self.batch_lines);
            if n > 0 && tx.send(Msg::Lines(lines, n)).is_err() {
                self.dropped += n;
            }
        }
        self.tx = None; // closing the channel ends the writer's loop
        let result = match self.writer.take().map(JoinHandle::join) {
            Some(Ok(Ok(written))) => Ok(RecordStats {
                written,
                dropped: self.dropped,
            }),
            Some(Ok(Err(source))) => Err(RecordError {
                path: self.path.clone(),
                source,
            }),
            Some(Err(_)) | None => Err(RecordError {
                path: self.path.clone(),
                source: io::Error::other("the writer thread panicked"),
            }),
        };
        let out = clone_result(&result, &self.path);
        self.result = Some(result);
        out
    }
}

fn clone_result(
    r: &Result<RecordStats, RecordError>,
    path: &Path,
) -> Result<RecordStats, RecordError> {
    match r {
        Ok(s) => Ok(*s),
        Err(e) => Err(RecordError {
            path: path.to_path_buf(),
            source: io::Error::new(e.source.kind(), e.source.to_string()),
        }),
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Flush on every exit path, including a panic unwinding the control thread.
        let _ = self.finish();
    }
}

/// One line of a candump log (`candump -l` format, what `canplayer`, python-can's
/// `can.player` / `can.io.CanutilsLogReader` and `cantools decode` read):
/// `(seconds.micros) iface ID#DATA` for classic frames, `ID##F DATA` for CAN FD frames
/// with flags nibble F (bit 0: bit-rate switch). Ids are 3 hex digits, extended 8.
pub fn candump_line(
    time_s: f64,
    iface: &str,
    id: u32,
    extended: bool,
    data: &[u8],
    fd_flags: Option<u8>,
) -> String {
    let mut s = String::with_capacity(40 + 2 * data.len());
    push_candump_line(&mut s, time_s, iface, id, extended, data, fd_flags);
    s
}

/// [`candump_line`], appended to `out`. Digit by digit, not by `write!`: a demo writes
/// ~180 000 of these lines.
pub fn push_candump_line(
    out: &mut String,
    time_s: f64,
    iface: &str,
    id: u32,
    extended: bool,
    data: &[u8],
    fd_flags: Option<u8>,
) {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let hex_digits = |out: &mut String, value: u32, digits: u32| {
        // At least `digits` digits, more when the value needs them (as `{:0N X}`).
        let needed = (32 - value.leading_zeros()).div_ceil(4).max(digits);
        for k in (0..needed).rev() {
            out.push(char::from(HEX[((value >> (4 * k)) & 0xF) as usize]));
        }
    };
    let micros = (time_s.max(0.0) * 1e6).round() as u64;
    out.push('(');
    crate::fixed_decimal::push_u64(out, micros / 1_000_000);
    out.push('.');
    let frac = micros % 1_000_000;
    for k in (0..6).rev() {
        out.push(char::from(b'0' + ((frac / 10u64.pow(k)) % 10) as u8));
    }
    out.push_str(") ");
    out.push_str(iface);
    out.push(' ');
    hex_digits(out, id, if extended { 8 } else { 3 });
    match fd_flags {
        Some(f) => {
            out.push_str("##");
            hex_digits(out, u32::from(f & 0xF), 1);
        }
        None => out.push('#'),
    }
    for b in data {
        out.push(char::from(HEX[usize::from(b >> 4)]));
        out.push(char::from(HEX[usize::from(b & 0xF)]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_survive_drop_and_are_counted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        {
            let mut r = Recorder::create(&path, &["a,b".into()], 1 << 16).unwrap();
            for k in 0..1000 {
                r.record(format!("{k},{}", k * 2));
            }
            // dropped without finish(): Drop must flush
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 1001);
        assert_eq!(lines[0], "a,b");
        assert_eq!(lines[1000], "999,1998");
    }

    #[test]
    fn a_full_queue_drops_and_counts_never_blocks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        let mut r = Recorder::create(&path, &[], 1).unwrap();
        for k in 0..100_000 {
            r.record(format!("{k}"));
        }
        let stats = r.finish().unwrap();
        assert_eq!(stats.written + stats.dropped, 100_000);
        let lines = std::fs::read_to_string(&path).unwrap().lines().count() as u64;
        assert_eq!(lines, stats.written);
    }

    #[test]
    fn lines_survive_a_panicking_producer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.csv");
        let p2 = path.clone();
        let result = std::thread::spawn(move || {
            let mut r = Recorder::create(&p2, &[], 1024).unwrap();
            r.record("before".into());
            panic!("worker dies");
        })
        .join();
        assert!(result.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "before\n");
    }

    #[test]
    fn unwritable_path_names_the_file() {
        let e = Recorder::create(Path::new("/nonexistent/x.csv"), &[], 4)
            .err()
            .unwrap();
        assert!(e.to_string().starts_with("/nonexistent/x.csv:"), "{e}");
    }

    #[test]
    fn candump_lines_are_what_format_writes() {
        let mut state = 7u64;
        for _ in 0..20_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = state >> 11;
            let time_s = (r % 100_000_000) as f64 * 1e-6 + (r % 7) as f64 * 1e-7;
            let extended = r & 1 == 1;
            let id = if extended {
                (r >> 3) as u32 & 0x1FFF_FFFF
            } else {
                (r >> 3) as u32 & 0x7FF
            };
            let data: Vec<u8> = (0..(r % 9) as usize)
                .map(|k| (r >> (8 + k)) as u8)
                .collect();
            let fd = (r & 2 == 2).then_some((r >> 5) as u8);
            let micros = (time_s.max(0.0) * 1e6).round() as u64;
            let mut want = format!("({}.{:06}) vcan0 ", micros / 1_000_000, micros % 1_000_000);
            want += &if extended {
                format!("{id:08X}")
            } else {
                format!("{id:03X}")
            };
            want += &fd.map_or("#".into(), |f| format!("##{:X}", f & 0xF));
            for b in &data {
                want += &format!("{b:02X}");
            }
            assert_eq!(candump_line(time_s, "vcan0", id, extended, &data, fd), want);
        }
    }

    #[test]
    fn candump_lines_match_can_utils_format() {
        assert_eq!(
            candump_line(1.5, "vcan0", 0x181, false, &[0x27, 0x06, 0xFF], None),
            "(1.500000) vcan0 181#2706FF"
        );
        assert_eq!(
            candump_line(0.0, "vcan1", 0x80, false, &[], None),
            "(0.000000) vcan1 080#"
        );
        assert_eq!(
            candump_line(2.0, "can0", 0x1234567, true, &[1], None),
            "(2.000000) can0 01234567#01"
        );
        assert_eq!(
            candump_line(3.25, "vcan0", 0x123, false, &[0xAA; 12], Some(1)),
            "(3.250000) vcan0 123##1AAAAAAAAAAAAAAAAAAAAAAAA"
        );
    }
}

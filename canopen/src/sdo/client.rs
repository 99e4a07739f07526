//! The SDO client: one transfer at a time to one server.
//!
//! The master feeds every received frame to every service; the client looks only at its
//! server's response COB-ID and leaves everything else alone. Its timeout runs from the
//! last request it sent and is reset only by its own server's responses, so a busy bus
//! (PDOs, heartbeats) can neither hold it off nor be swallowed by it.

use core::fmt;

use tether_hal::time::Duration;
use tether_hal::Instant;

use super::*;
use crate::cob::{self, NodeId};
use crate::frame::CanMsg;
use crate::queue::Queue;

/// How a transfer failed.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum SdoFailure {
    /// The server aborted with this raw code ([`AbortCode::try_from`] names it).
    ServerAbort(u32),
    /// No response within the timeout; the client sent abort 0x05040000.
    Timeout,
    /// The response broke the protocol; the client aborted with this code.
    Protocol(AbortCode),
}

impl fmt::Display for SdoFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SdoFailure::ServerAbort(raw) => match AbortCode::try_from(*raw) {
                Ok(code) => write!(f, "server aborted: {code}"),
                Err(e) => write!(f, "server aborted: {e}"),
            },
            SdoFailure::Timeout => write!(f, "SDO server did not answer in time"),
            SdoFailure::Protocol(code) => write!(f, "bad SDO response, client aborted: {code}"),
        }
    }
}

/// What a finished transfer produced.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum SdoClientEvent {
    /// An upload completed.
    ReadDone {
        /// The object read.
        addr: ObjectAddr,
        /// Its bytes.
        data: SdoData,
    },
    /// A download completed.
    WriteDone {
        /// The object written.
        addr: ObjectAddr,
    },
    /// A transfer failed.
    Failed {
        /// The object.
        addr: ObjectAddr,
        /// Why.
        error: SdoFailure,
    },
}

/// A request the client cannot start.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum SdoClientError {
    /// A transfer is already open; wait for its event.
    Busy,
    /// More than [`SDO_BUFFER_LEN`] bytes to write.
    TooLong(usize),
}

impl fmt::Display for SdoClientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SdoClientError::Busy => write!(f, "an SDO transfer to this node is already open"),
            SdoClientError::TooLong(n) => {
                write!(f, "{n} bytes exceed the SDO buffer of {SDO_BUFFER_LEN}")
            }
        }
    }
}

impl core::error::Error for SdoClientError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Idle,
    InitUpload {
        addr: ObjectAddr,
    },
    Upload {
        addr: ObjectAddr,
        toggle: bool,
        size: Option<usize>,
        len: usize,
    },
    InitDownload {
        addr: ObjectAddr,
        len: usize,
        expedited: bool,
    },
    Download {
        addr: ObjectAddr,
        /// Toggle of the segment in flight.
        toggle: bool,
        /// Start of the next segment to send.
        next: usize,
        len: usize,
        last_sent: bool,
    },
}

/// SDO client for the server on one node.
#[derive(Clone, Debug)]
pub struct SdoClient {
    tx_cob: u16,
    rx_cob: u16,
    timeout: Duration,
    state: State,
    deadline: Option<Instant>,
    buf: [u8; SDO_BUFFER_LEN],
    out: Queue<CanMsg, 2>,
    event: Option<SdoClientEvent>,
}

impl SdoClient {
    /// A client for the default SDO server of `server`.
    pub const fn new(server: NodeId) -> Self {
        SdoClient {
            tx_cob: cob::sdo_rx(server),
            rx_cob: cob::sdo_tx(server),
            timeout: DEFAULT_TIMEOUT,
            state: State::Idle,
            deadline: None,
            buf: [0; SDO_BUFFER_LEN],
            out: Queue::new(),
            event: None,
        }
    }

    /// Set the response timeout.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// True when no transfer is open (a finished transfer's event may still be waiting).
    pub fn is_idle(&self) -> bool {
        self.state == State::Idle
    }

    /// Start reading `addr`.
    pub fn read(&mut self, now: Instant, addr: ObjectAddr) -> Result<(), SdoClientError> {
        if !self.is_idle() {
            return Err(SdoClientError::Busy);
        }
        let mut d = [0u8; 8];
        d[0] = CCS_INITIATE_UPLOAD << 5;
        addr.write_to(&mut d);
        self.state = State::InitUpload { addr };
        self.request(now, d);
        Ok(())
    }

    /// Start writing `data` to `addr`: expedited for 1–4 bytes, segmented otherwise
    /// (including 0 bytes), size always indicated.
    pub fn write(
        &mut self,
        now: Instant,
        addr: ObjectAddr,
        data: &[u8],
    ) -> Result<(), SdoClientError> {
        if !self.is_idle() {
            return Err(SdoClientError::Busy);
        }
        let len = data.len();
        if len > SDO_BUFFER_LEN {
            return Err(SdoClientError::TooLong(len));
        }
        self.buf[..len].copy_from_slice(data);
        let mut d = [0u8; 8];
        addr.write_to(&mut d);
        let expedited = (1..=4).contains(&len);
        if expedited {
            d[0] = (CCS_INITIATE_DOWNLOAD << 5) | (((4 - len) as u8) << 2) | 0x03;
            d[4..4 + len].copy_from_slice(data);
        } else {
            d[0] = (CCS_INITIATE_DOWNLOAD << 5) | 0x01;
            d[4..].copy_from_slice(&(len as u32).to_le_bytes());
        }
        self.state = State::InitDownload {
            addr,
            len,
            expedited,
        };
        self.request(now, d);
        Ok(())
    }

    /// Abandon the open transfer, telling the server with `code`. No event follows.
    pub fn cancel(&mut self, code: AbortCode) {
        if let Some(addr) = self.addr() {
            self.send(abort_data(addr, code));
        }
        self.state = State::Idle;
        self.deadline = None;
    }

    /// Next frame to send.
    pub fn poll_transmit(&mut self) -> Option<CanMsg> {
        self.out.pop()
    }

    /// The finished transfer's outcome, once.
    pub fn poll_event(&mut self) -> Option<SdoClientEvent> {
        self.event.take()
    }

    /// When the open transfer times out.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    /// Fail the open transfer if its server did not answer in time.
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.deadline.is_some_and(|d| d <= now) {
            self.fail(Some(AbortCode::Timeout), SdoFailure::Timeout);
        }
    }

    /// Feed a received frame. Returns true only if it is this client's server response
    /// and a transfer was waiting for it; every other frame is left for other services.
    pub fn handle(&mut self, now: Instant, msg: &CanMsg) -> bool {
        if msg.id() != self.rx_cob || self.is_idle() {
            return false;
        }
        let d = msg.padded();
        let scs = d[0] >> 5;
        let addr_in = ObjectAddr::from_frame(&d);
        let Some(addr) = self.addr() else {
            return false;
        };
        if scs == CS_ABORT {
            // An abort for another object is a stale answer to an earlier transfer.
            if addr_in == addr || !self.in_initiate() {
                let code = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                self.fail(None, SdoFailure::ServerAbort(code));
            }
            return true;
        }
        // An initiate answer of either kind for another object is a late answer to an
        // earlier transfer that timed out (a read answered after the client gave up, then a
        // write started): not this transfer's, and no reason to fail it.
        let initiate_answer = matches!(scs, SCS_INITIATE_UPLOAD | SCS_INITIATE_DOWNLOAD);
        if self.in_initiate() && initiate_answer && addr_in != addr {
            return true;
        }
        match self.state {
            State::Idle => return false,
            State::InitUpload { addr } => {
                if scs != SCS_INITIATE_UPLOAD {
                    return self.protocol_error();
                }
                self.on_initiate_upload(now, addr, &d);
            }
            State::Upload {
                addr,
                toggle,
                size,
                len,
            } => {
                if scs != SCS_UPLOAD_SEGMENT {
                    return self.protocol_error();
                }
                if (d[0] & TOGGLE != 0) != toggle {
                    self.fail(
                        Some(AbortCode::ToggleNotAlternated),
                        SdoFailure::Protocol(AbortCode::ToggleNotAlternated),
                    );
                    return true;
                }
                let count = 7 - usize::from((d[0] >> 1) & 0x07);
                let end = len + count;
                if end > SDO_BUFFER_LEN {
                    self.fail(
                        Some(AbortCode::OutOfMemory),
                        SdoFailure::Protocol(AbortCode::OutOfMemory),
                    );
                    return true;
                }
                self.buf[len..end].copy_from_slice(&d[1..1 + count]);
                let last = d[0] & 0x01 != 0;
                if last {
                    if size.is_some_and(|s| s != end) {
                        self.fail(
                            Some(AbortCode::LengthMismatch),
                            SdoFailure::Protocol(AbortCode::LengthMismatch),
                        );
                    } else {
                        let data = SdoData::new(&self.buf[..end]);
                        self.finish(SdoClientEvent::ReadDone { addr, data });
                    }
                } else {
                    self.state = State::Upload {
                        addr,
                        toggle: !toggle,
                        size,
                        len: end,
                    };
                    self.request(now, upload_segment_request(!toggle));
                }
            }
            State::InitDownload {
                addr,
                len,
                expedited,
            } => {
                if scs != SCS_INITIATE_DOWNLOAD {
                    return self.protocol_error();
                }
                if expedited {
                    self.finish(SdoClientEvent::WriteDone { addr });
                } else {
                    self.send_download_segment(now, addr, false, 0, len);
                }
            }
            State::Download {
                addr,
                toggle,
                next,
                len,
                last_sent,
            } => {
                if scs != SCS_DOWNLOAD_SEGMENT {
                    return self.protocol_error();
                }
                if (d[0] & TOGGLE != 0) != toggle {
                    self.fail(
                        Some(AbortCode::ToggleNotAlternated),
                        SdoFailure::Protocol(AbortCode::ToggleNotAlternated),
                    );
                    return true;
                }
                if last_sent {
                    self.finish(SdoClientEvent::WriteDone { addr });
                } else {
                    self.send_download_segment(now, addr, !toggle, next, len);
                }
            }
        }
        true
    }

    fn on_initiate_upload(&mut self, now: Instant, addr: ObjectAddr, d: &[u8; 8]) {
        let expedited = d[0] & 0x02 != 0;
        let size_indicated = d[0] & 0x01 != 0;
        if expedited {
            let n = if size_indicated {
                4 - usize::from((d[0] >> 2) & 0x03)
            } else {
                4
            };
            let data = SdoData::new(&d[4..4 + n]);
            return self.finish(SdoClientEvent::ReadDone { addr, data });
        }
        let size = size_indicated.then(|| u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize);
        if size.is_some_and(|s| s > SDO_BUFFER_LEN) {
            return self.fail(
                Some(AbortCode::OutOfMemory),
                SdoFailure::Protocol(AbortCode::OutOfMemory),
            );
        }
        self.state = State::Upload {
            addr,
            toggle: false,
            size,
            len: 0,
        };
        self.request(now, upload_segment_request(false));
    }

    /// Send the segment starting at `pos`; the last one (possibly empty) carries c = 1.
    fn send_download_segment(
        &mut self,
        now: Instant,
        addr: ObjectAddr,
        toggle: bool,
        pos: usize,
        len: usize,
    ) {
        let end = (pos + 7).min(len);
        let last = end == len;
        let d = segment_data(CCS_DOWNLOAD_SEGMENT, toggle, &self.buf[pos..end], last);
        self.state = State::Download {
            addr,
            toggle,
            next: end,
            len,
            last_sent: last,
        };
        self.request(now, d);
    }

    fn addr(&self) -> Option<ObjectAddr> {
        match self.state {
            State::Idle => None,
            State::InitUpload { addr }
            | State::Upload { addr, .. }
            | State::InitDownload { addr, .. }
            | State::Download { addr, .. } => Some(addr),
        }
    }

    fn in_initiate(&self) -> bool {
        matches!(
            self.state,
            State::InitUpload { .. } | State::InitDownload { .. }
        )
    }

    fn request(&mut self, now: Instant, d: [u8; 8]) {
        self.send(d);
        self.deadline = Some(now + self.timeout);
    }

    fn send(&mut self, d: [u8; 8]) {
        self.out.push(CanMsg::from_parts(self.tx_cob, d, 8));
    }

    fn protocol_error(&mut self) -> bool {
        self.fail(
            Some(AbortCode::InvalidCommand),
            SdoFailure::Protocol(AbortCode::InvalidCommand),
        );
        true
    }

    fn fail(&mut self, send_abort: Option<AbortCode>, error: SdoFailure) {
        let Some(addr) = self.addr() else { return };
        if let Some(code) = send_abort {
            self.send(abort_data(addr, code));
        }
        self.finish(SdoClientEvent::Failed { addr, error });
    }

    fn finish(&mut self, event: SdoClientEvent) {
        self.state = State::Idle;
        self.deadline = None;
        self.event = Some(event);
    }
}

fn upload_segment_request(toggle: bool) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[0] = (CCS_UPLOAD_SEGMENT << 5) | if toggle { TOGGLE } else { 0 };
    d
}

//! The SDO server: answers every request on its receive COB-ID with a response or an
//! abort (client aborts excepted, which CiA 301 leaves unanswered).

use tether_hal::time::Duration;
use tether_hal::Instant;

use super::*;
use crate::cob::{self, NodeId};
use crate::frame::CanMsg;
use crate::queue::Queue;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Idle,
    /// Segmented download in progress: `len` bytes received into the buffer.
    Download {
        addr: ObjectAddr,
        toggle: bool,
        size: Option<usize>,
        len: usize,
    },
    /// Segmented upload in progress: the object was copied into the buffer at initiate.
    Upload {
        addr: ObjectAddr,
        toggle: bool,
        len: usize,
        pos: usize,
    },
}

/// SDO server state machine (one transfer at a time).
///
/// Feed requests with [`SdoServer::handle`], then drain [`SdoServer::poll_transmit`]; a
/// segmented transfer that stalls for longer than the timeout is aborted with
/// [`AbortCode::Timeout`] by [`SdoServer::handle_timeout`].
#[derive(Clone, Debug)]
pub struct SdoServer {
    rx_cob: u16,
    tx_cob: u16,
    timeout: Duration,
    state: State,
    deadline: Option<Instant>,
    buf: [u8; SDO_BUFFER_LEN],
    out: Queue<CanMsg, 4>,
}

impl SdoServer {
    /// The default server of `node` (requests on 0x600 + node, responses on 0x580 + node).
    pub const fn new(node: NodeId) -> Self {
        SdoServer {
            rx_cob: cob::sdo_rx(node),
            tx_cob: cob::sdo_tx(node),
            timeout: DEFAULT_TIMEOUT,
            state: State::Idle,
            deadline: None,
            buf: [0; SDO_BUFFER_LEN],
            out: Queue::new(),
        }
    }

    /// Set how long a segmented transfer may stall before the server aborts it.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// True while a segmented transfer is open.
    pub fn is_busy(&self) -> bool {
        self.state != State::Idle
    }

    /// Drop any open transfer and pending response (NMT reset).
    pub fn reset(&mut self) {
        self.state = State::Idle;
        self.deadline = None;
        self.out.clear();
    }

    /// Next response frame.
    pub fn poll_transmit(&mut self) -> Option<CanMsg> {
        self.out.pop()
    }

    /// Deadline of the open segmented transfer.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    /// Abort a stalled transfer.
    pub fn handle_timeout(&mut self, now: Instant) {
        if self.deadline.is_some_and(|d| d <= now) {
            let addr = self.addr().unwrap_or(ObjectAddr::new(0, 0));
            self.abort(addr, AbortCode::Timeout);
        }
    }

    fn addr(&self) -> Option<ObjectAddr> {
        match self.state {
            State::Idle => None,
            State::Download { addr, .. } | State::Upload { addr, .. } => Some(addr),
        }
    }

    fn send(&mut self, data: [u8; 8]) {
        self.out.push(CanMsg::from_parts(self.tx_cob, data, 8));
    }

    fn abort(&mut self, addr: ObjectAddr, code: AbortCode) {
        self.send(abort_data(addr, code));
        self.state = State::Idle;
        self.deadline = None;
    }

    /// Feed a frame; returns false (and does nothing) unless it is a request to this
    /// server. Frames shorter than 8 bytes are read as if zero-padded.
    pub fn handle(&mut self, now: Instant, msg: &CanMsg, backend: &mut impl SdoBackend) -> bool {
        if msg.id() != self.rx_cob {
            return false;
        }
        let d = msg.padded();
        match d[0] >> 5 {
            CCS_INITIATE_DOWNLOAD => self.initiate_download(now, &d, backend),
            CCS_DOWNLOAD_SEGMENT => self.download_segment(now, &d, backend),
            CCS_INITIATE_UPLOAD => self.initiate_upload(now, &d, backend),
            CCS_UPLOAD_SEGMENT => self.upload_segment(now, &d),
            CS_ABORT => {
                self.state = State::Idle;
                self.deadline = None;
            }
            // Block upload/download (5, 6) and the undefined 7.
            _ => {
                let addr = self.addr().unwrap_or(ObjectAddr::from_frame(&d));
                self.abort(addr, AbortCode::InvalidCommand);
            }
        }
        true
    }

    fn initiate_download(&mut self, now: Instant, d: &[u8; 8], backend: &mut impl SdoBackend) {
        // A new initiate replaces any open transfer: the client has given up on it.
        self.state = State::Idle;
        self.deadline = None;
        let addr = ObjectAddr::from_frame(d);
        let expedited = d[0] & 0x02 != 0;
        let size_indicated = d[0] & 0x01 != 0;
        let mut ok = [0u8; 8];
        ok[0] = SCS_INITIATE_DOWNLOAD << 5;
        addr.write_to(&mut ok);
        if expedited {
            let len = if size_indicated {
                4 - usize::from((d[0] >> 2) & 0x03)
            } else {
                backend.size(addr).unwrap_or(4).min(4)
            };
            match backend.download(addr, &d[4..4 + len]) {
                Ok(()) => self.send(ok),
                Err(code) => self.abort(addr, code),
            }
            return;
        }
        let size = size_indicated.then(|| u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize);
        if size.is_some_and(|s| s > SDO_BUFFER_LEN) {
            // Check the object first: a wrong address deserves its own abort code.
            let code = backend
                .begin_download(addr, size)
                .err()
                .unwrap_or(AbortCode::OutOfMemory);
            return self.abort(addr, code);
        }
        if let Err(code) = backend.begin_download(addr, size) {
            return self.abort(addr, code);
        }
        self.state = State::Download {
            addr,
            toggle: false,
            size,
            len: 0,
        };
        self.deadline = Some(now + self.timeout);
        self.send(ok);
    }

    fn download_segment(&mut self, now: Instant, d: &[u8; 8], backend: &mut impl SdoBackend) {
        let State::Download {
            addr,
            toggle,
            size,
            len,
        } = self.state
        else {
            let addr = self.addr().unwrap_or(ObjectAddr::new(0, 0));
            return self.abort(addr, AbortCode::InvalidCommand);
        };
        if (d[0] & TOGGLE != 0) != toggle {
            return self.abort(addr, AbortCode::ToggleNotAlternated);
        }
        let count = 7 - usize::from((d[0] >> 1) & 0x07);
        let last = d[0] & 0x01 != 0;
        let end = len + count;
        if end > SDO_BUFFER_LEN {
            return self.abort(addr, AbortCode::OutOfMemory);
        }
        if size.is_some_and(|s| end > s || (last && end != s)) {
            return self.abort(addr, AbortCode::LengthMismatch);
        }
        self.buf[len..end].copy_from_slice(&d[1..1 + count]);
        let mut ok = [0u8; 8];
        ok[0] = (SCS_DOWNLOAD_SEGMENT << 5) | (d[0] & TOGGLE);
        if last {
            let data = self.buf;
            match backend.download(addr, &data[..end]) {
                Ok(()) => {
                    self.state = State::Idle;
                    self.deadline = None;
                    self.send(ok);
                }
                Err(code) => self.abort(addr, code),
            }
            return;
        }
        self.state = State::Download {
            addr,
            toggle: !toggle,
            size,
            len: end,
        };
        self.deadline = Some(now + self.timeout);
        self.send(ok);
    }

    fn initiate_upload(&mut self, now: Instant, d: &[u8; 8], backend: &mut impl SdoBackend) {
        self.state = State::Idle;
        self.deadline = None;
        let addr = ObjectAddr::from_frame(d);
        let len = match backend.upload(addr, &mut self.buf) {
            Ok(len) => len.min(SDO_BUFFER_LEN),
            Err(code) => return self.abort(addr, code),
        };
        let mut r = [0u8; 8];
        addr.write_to(&mut r);
        if (1..=4).contains(&len) {
            // Expedited, size indicated: n = 4 - len unused bytes.
            r[0] = (SCS_INITIATE_UPLOAD << 5) | (((4 - len) as u8) << 2) | 0x03;
            r[4..4 + len].copy_from_slice(&self.buf[..len]);
            return self.send(r);
        }
        r[0] = (SCS_INITIATE_UPLOAD << 5) | 0x01;
        r[4..].copy_from_slice(&(len as u32).to_le_bytes());
        self.state = State::Upload {
            addr,
            toggle: false,
            len,
            pos: 0,
        };
        self.deadline = Some(now + self.timeout);
        self.send(r);
    }

    fn upload_segment(&mut self, now: Instant, d: &[u8; 8]) {
        let State::Upload {
            addr,
            toggle,
            len,
            pos,
        } = self.state
        else {
            let addr = self.addr().unwrap_or(ObjectAddr::new(0, 0));
            return self.abort(addr, AbortCode::InvalidCommand);
        };
        if (d[0] & TOGGLE != 0) != toggle {
            return self.abort(addr, AbortCode::ToggleNotAlternated);
        }
        let end = (pos + 7).min(len);
        let last = end == len;
        let r = segment_data(SCS_UPLOAD_SEGMENT, toggle, &self.buf[pos..end], last);
        if last {
            self.state = State::Idle;
            self.deadline = None;
        } else {
            self.state = State::Upload {
                addr,
                toggle: !toggle,
                len,
                pos: end,
            };
            self.deadline = Some(now + self.timeout);
        }
        self.send(r);
    }
}

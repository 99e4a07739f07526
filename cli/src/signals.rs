//! SIGINT and SIGTERM: both set the run's stop flag, and the one that came decides the exit
//! code, 128 + its number (130 for SIGINT, 143 for SIGTERM), as shells and service managers
//! expect.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;

/// The number of the signal that interrupted this process, 0 while none did. A process has
/// one such fact, so it lives in one place.
static RECEIVED: AtomicU8 = AtomicU8::new(0);

const SIGINT: u8 = 2;
const SIGTERM: u8 = 15;

fn received(number: u8, stop: &AtomicBool) {
    // The first signal decides: a second one (Ctrl-C twice) does not change the code.
    let _ = RECEIVED.compare_exchange(0, number, Ordering::AcqRel, Ordering::Acquire);
    stop.store(true, Ordering::Relaxed);
    tracing::info!(signal = number, "signal received: stopping");
}

/// Spawn the handlers on the current tokio runtime; they set `stop`.
pub fn install(stop: &Arc<AtomicBool>) {
    {
        let stop = stop.clone();
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                received(SIGINT, &stop);
            }
        });
    }
    #[cfg(unix)]
    {
        let stop = stop.clone();
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::spawn(async move {
                    term.recv().await;
                    received(SIGTERM, &stop);
                });
            }
            Err(e) => tracing::warn!("cannot install the SIGTERM handler: {e}"),
        }
    }
}

/// The exit code of an interrupted run: 128 + the signal's number; 130 when no signal was
/// recorded (an interrupt reported some other way counts as Ctrl-C).
pub fn interrupted_exit_code() -> u8 {
    match RECEIVED.load(Ordering::Acquire) {
        0 => 128 + SIGINT,
        n => 128 + n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_signal_decides_the_exit_code() {
        let stop = AtomicBool::new(false);
        assert_eq!(interrupted_exit_code(), 130);
        received(SIGTERM, &stop);
        received(SIGINT, &stop);
        assert!(stop.load(Ordering::Relaxed));
        assert_eq!(interrupted_exit_code(), 143);
    }
}

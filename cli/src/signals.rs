//! SIGINT and SIGTERM: both set the run's stop flag, and the one that came decides the exit
//! code, 128 + its number (130 for SIGINT, 143 for SIGTERM), as shells and service managers
//! expect.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;

/// The number of the signal that interrupted this process, 0 while none did. A process has
/// one such fact, so it lives in one place.
static RECEIVED: AtomicU8 = AtomicU8::new(0);

const SIGINT: u8 = 2;
#[cfg(test)]
const SIGTERM: u8 = 15;

fn received(number: u8, stop: &AtomicBool) {
    // The first signal decides: a second one (Ctrl-C twice) does not change the code.
    let _ = RECEIVED.compare_exchange(0, number, Ordering::AcqRel, Ordering::Acquire);
    stop.store(true, Ordering::Relaxed);
    tracing::info!(signal = number, "signal received: stopping");
}

/// Handle both signals on a thread of their own, which sets `stop`: the in-process demo
/// runs its whole experiment inside one poll of its future, so a handler that needs the
/// async runtime to be polled would never run.
pub fn install(stop: &Arc<AtomicBool>) {
    let mut signals = match signal_hook::iterator::Signals::new([
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
    ]) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!("cannot install the SIGINT/SIGTERM handlers: {e}");
            return;
        }
    };
    let stop = stop.clone();
    let spawned = std::thread::Builder::new()
        .name("tether-signals".into())
        .spawn(move || {
            for number in signals.forever() {
                received(u8::try_from(number).unwrap_or(SIGINT), &stop);
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the signal thread: {e}");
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

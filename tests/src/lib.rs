//! Helpers shared by Tether's integration tests (`tests/tests/*.rs`).

pub mod sim;

pub mod vcan {
    //! Tests that need vcan0/vcan1 run only under `tests/vcan/run.sh`, which brings the
    //! interfaces up (natively or in a VM) and sets `TETHER_VCAN=1`. Elsewhere they say
    //! they were skipped and return; under run.sh they run and fail on any error.

    /// The variable `tests/vcan/run.sh` sets.
    pub const ENV: &str = "TETHER_VCAN";

    /// True when vcan is available; otherwise prints the skip line for `test` to stderr.
    ///
    /// The line is written to the stderr handle itself, not through `eprintln!`, which the
    /// test harness captures: a skip must show in the output of a passing run.
    pub fn available(test: &str) -> bool {
        use std::io::Write;
        if std::env::var_os(ENV).is_some_and(|v| !v.is_empty()) {
            return true;
        }
        let line = format!("SKIPPED (no vcan; run through tests/vcan/run.sh): {test}\n");
        // Nothing sensible to do if stderr is gone.
        let _ = std::io::stderr().lock().write_all(line.as_bytes());
        false
    }
}

/// Returns from the calling test, after printing the skip line, unless vcan is available.
#[macro_export]
macro_rules! require_vcan {
    ($test:expr) => {
        if !$crate::vcan::available($test) {
            return;
        }
    };
}

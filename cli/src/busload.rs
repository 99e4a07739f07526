//! `tether bus-load`: the bits one cycle puts on each bus and the load that makes.

use serde::Serialize;
use tether_drivers::cia402::{FrameBudget, RigBusConfig, RigCore};
use tether_host::busload::{BusLoad, CycleLayout};

/// One bus' budget.
#[derive(Clone, Debug, Serialize)]
pub struct BusBudget {
    /// Rig name.
    pub rig: String,
    /// Nominal bitrate, bit/s.
    pub bitrate_bit_s: f64,
    /// SYNC period, s.
    pub period_s: f64,
    /// Frames of a cycle.
    pub frames: Vec<FrameBudget>,
    /// Steady state (event-driven frames at their usual rate).
    pub steady: BusLoad,
    /// Worst case (event-driven frames at their highest allowed rate).
    pub worst: BusLoad,
}

/// The budget of one rig bus configuration.
pub fn budget(config: &RigBusConfig, bitrate_bit_s: f64) -> Result<BusBudget, String> {
    let core = RigCore::new(config.clone()).map_err(|e| format!("{}: {e}", config.name))?;
    let frames = core.frame_budget();
    let layout = |worst: bool| {
        let mut l = CycleLayout::default();
        for f in &frames {
            l.push(
                f.name.clone(),
                f.data_len,
                false,
                if worst {
                    f.worst_per_cycle
                } else {
                    f.per_cycle
                },
            );
        }
        l
    };
    let period_s = config.cycle_period_us as f64 * 1e-6;
    Ok(BusBudget {
        rig: config.name.clone(),
        bitrate_bit_s,
        period_s,
        steady: layout(false).load(bitrate_bit_s, bitrate_bit_s, period_s),
        worst: layout(true).load(bitrate_bit_s, bitrate_bit_s, period_s),
        frames,
    })
}

/// A table a person can read.
pub fn table(b: &BusBudget) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} bus: {:.0} kbit/s, SYNC every {:.1} ms",
        b.rig,
        b.bitrate_bit_s / 1e3,
        b.period_s * 1e3
    );
    let _ = writeln!(
        s,
        "  {:<44} {:>5} {:>10} {:>10}",
        "frame", "bytes", "per cycle", "worst"
    );
    for f in &b.frames {
        let _ = writeln!(
            s,
            "  {:<44} {:>5} {:>10.2} {:>10.2}",
            f.name, f.data_len, f.per_cycle, f.worst_per_cycle
        );
    }
    for (label, l) in [("steady", &b.steady), ("worst", &b.worst)] {
        let _ = writeln!(
            s,
            "  {label:<7} {:>6.0} bits/cycle (worst-case stuffing) = {:>6.3} ms on the wire = {:>5.1} % load; fits up to {:.0} Hz",
            l.nominal_bits,
            l.wire_time_s * 1e3,
            l.load * 100.0,
            l.max_rate_hz
        );
    }
    s
}

//! `tether bus-load`: the bits one cycle puts on each bus and the load that makes.

use serde::Serialize;
use tether_drivers::cia402::budget::{BusLoad, CycleLayout};
use tether_drivers::cia402::{FrameBudget, RigBusConfig, RigCore};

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

/// What a budget says against the ceiling `max_percent`: `Err` (refuse the run) when one
/// cycle's steady traffic takes more of the bus, `Ok(Some(warning))` when only the worst
/// case (every event-driven frame at its highest allowed rate, a fault storm) exceeds the
/// bus, `Ok(None)` when it all fits.
pub fn verdict(b: &BusBudget, max_percent: f64) -> Result<Option<String>, String> {
    let steady = b.steady.load * 100.0;
    if steady > max_percent {
        return Err(format!(
            "the {} bus needs {:.0} bits per cycle = {:.3} ms on the wire of every {:.1} ms SYNC \
             period at {:.0} kbit/s: {steady:.1} % of the bus, more than \
             run.max_bus_load_percent = {max_percent} %; lengthen run.period_us (it fits up to \
             {:.0} Hz), raise {}.bitrate_bit_s or use CAN FD (`tether bus-load` shows the frames)",
            b.rig,
            b.steady.nominal_bits,
            b.steady.wire_time_s * 1e3,
            b.period_s * 1e3,
            b.bitrate_bit_s / 1e3,
            b.steady.max_rate_hz * max_percent / 100.0,
            b.rig,
        ));
    }
    let worst = b.worst.load * 100.0;
    Ok((worst > 100.0).then(|| {
        format!(
            "the {} bus at worst (every event-driven frame at its highest allowed rate) needs \
             {worst:.1} % of the bus: in such a burst frames queue into the next SYNC period \
             (steady: {steady:.1} %)",
            b.rig
        )
    }))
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

//! A peer on any bus `BusSpec` names, for tests against other implementations
//! (`tests/python/test_udp_multicast.py` runs it against python-can):
//!
//! ```text
//! udp_multicast_peer send BUS FRAME...     send the frames, print `sent N`
//! udp_multicast_peer recv BUS N [MS]       print `ready`, then each of N frames as it comes
//!                                          (at most MS ms of waiting, default 5000), then
//!                                          `stats …`; exit 1 if fewer came
//! ```
//!
//! FRAME is can-utils' `cansend` syntax: `123#0102`, `1ABCDE00#DEAD` (eight hex digits:
//! an extended id), `701#R1` (remote, length 1), `456##1AABB` (FD; the digit after `##` is
//! the flags: 1 bit-rate switch, 2 error state indicator). Received frames are printed the
//! same way.

use std::process::ExitCode;
use std::time::Duration;

use tether_drivers::socketcan::id::FdFlags;
use tether_drivers::socketcan::{
    CanDataFrame, CanFdFrame, CanRemoteFrame, EmbeddedFrame, ExtendedId, Id, StandardId,
};
use tether_drivers::{AnyBus, BusSpec, CanAnyFrame, CanBus};

fn hex_bytes(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|b| u8::from_str_radix(b, 16).ok()))
        .collect()
}

fn parse_frame(s: &str) -> Option<CanAnyFrame> {
    let (id, rest) = s.split_once('#')?;
    let raw = u32::from_str_radix(id, 16).ok()?;
    let id = if id.len() == 8 {
        Id::Extended(ExtendedId::new(raw)?)
    } else {
        Id::Standard(StandardId::new(u16::try_from(raw).ok()?)?)
    };
    if let Some(fd) = rest.strip_prefix('#') {
        let flags = u8::from_str_radix(fd.get(..1)?, 16).ok()?;
        let mut f = FdFlags::empty();
        f.set(FdFlags::BRS, flags & 1 != 0);
        f.set(FdFlags::ESI, flags & 2 != 0);
        return CanFdFrame::with_flags(id, &hex_bytes(fd.get(1..)?)?, f).map(Into::into);
    }
    if let Some(n) = rest.strip_prefix('R') {
        let n = if n.is_empty() { 0 } else { n.parse().ok()? };
        return CanRemoteFrame::new_remote(id, n).map(Into::into);
    }
    CanDataFrame::new(id, &hex_bytes(rest)?).map(Into::into)
}

fn show(f: &CanAnyFrame) -> String {
    let id = match f.id() {
        Id::Standard(s) => format!("{:03X}", s.as_raw()),
        Id::Extended(e) => format!("{:08X}", e.as_raw()),
    };
    let data: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
    match f {
        CanAnyFrame::Remote(r) => format!("{id}#R{}", r.dlc()),
        CanAnyFrame::Fd(fd) => {
            let flags = u8::from(fd.is_brs()) | (u8::from(fd.is_esi()) << 1);
            format!("{id}##{flags:X}{data}")
        }
        _ => format!("{id}#{data}"),
    }
}

async fn run(args: &[String]) -> Result<bool, String> {
    let (cmd, bus) = match args {
        [cmd, bus, ..] => (cmd.as_str(), bus),
        _ => return Err("usage: udp_multicast_peer send|recv BUS …".into()),
    };
    let spec = BusSpec::parse(bus).map_err(|e| e.to_string())?;
    let bus = AnyBus::open(&spec).map_err(|e| e.to_string())?;
    match cmd {
        "send" => {
            let frames = args[2..]
                .iter()
                .map(|s| parse_frame(s).ok_or_else(|| format!("`{s}` is not a frame")))
                .collect::<Result<Vec<_>, _>>()?;
            for f in &frames {
                bus.send(f).await.map_err(|e| e.to_string())?;
            }
            println!("sent {}", frames.len());
            Ok(true)
        }
        "recv" => {
            let n: usize = args
                .get(2)
                .and_then(|s| s.parse().ok())
                .ok_or("recv needs a frame count")?;
            let ms: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5000);
            println!("ready");
            let deadline = tokio::time::Instant::now() + Duration::from_millis(ms);
            let mut got = 0;
            while got < n {
                match tokio::time::timeout_at(deadline, bus.recv()).await {
                    Ok(Ok(r)) => {
                        println!("{}", show(&r.frame));
                        got += 1;
                    }
                    Ok(Err(e)) if e.is_transient() => println!("error {e}"),
                    Ok(Err(e)) => return Err(e.to_string()),
                    Err(_) => break,
                }
            }
            let s = bus.stats();
            println!(
                "stats rx_frames={} rx_malformed={} rx_overflows={} echo_frames={}",
                s.rx_frames, s.rx_malformed, s.rx_overflows, s.echo_frames
            );
            Ok(got == n)
        }
        other => Err(format!("unknown command `{other}`: send or recv")),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("udp_multicast_peer: {e}");
            return ExitCode::from(2);
        }
    };
    match rt.block_on(run(&args)) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("udp_multicast_peer: {e}");
            ExitCode::from(2)
        }
    }
}

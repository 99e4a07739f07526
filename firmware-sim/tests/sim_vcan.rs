//! `tether-sim` as a separate process on vcan0 (docs/design.md §6 rung 4): ready line, SDO
//! bring-up, lock-step SYNC cycles answered with TPDOs, clean SIGTERM with a summary.
//!
//! Needs a kernel with vcan: runs only with `TETHER_VCAN=1` (tests/vcan/run.sh sets it
//! and brings up vcan0), and says it skipped otherwise.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use tether_canopen::master::{Master, MasterEvent};
use tether_canopen::nmt::{NmtCommand, Target};
use tether_canopen::sdo::{ObjectAddr, SdoClientEvent};
use tether_canopen::NodeId;
use tether_drivers::{CanAnyFrame, CanBus, SocketCanBus};
use tether_hal::can::{standard_raw, Frame};
use tether_hal::Instant;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

async fn recv<B: CanBus>(bus: &B) -> CanAnyFrame {
    tokio::time::timeout(Duration::from_secs(30), bus.recv())
        .await
        .expect("tether-sim answers on vcan0")
        .unwrap()
        .frame
}

async fn flush<B: CanBus>(bus: &B, master: &mut Master<8>) {
    while let Some(f) = master.poll_transmit::<CanAnyFrame>() {
        bus.send(&f).await.unwrap();
    }
}

async fn sdo_write<B: CanBus>(bus: &B, m: &mut Master<8>, id: u8, index: u16, data: &[u8]) {
    m.sdo_write(Instant::ZERO, node(id), ObjectAddr::new(index, 0), data)
        .unwrap();
    flush(bus, m).await;
    loop {
        let f = recv(bus).await;
        m.handle_frame(Instant::ZERO, &f);
        while let Some(e) = m.poll_event() {
            if let MasterEvent::Sdo { node: n, event } = e {
                assert_eq!(n, node(id));
                assert!(
                    matches!(event, SdoClientEvent::WriteDone { .. }),
                    "{event:?}"
                );
                return;
            }
        }
    }
}

#[test]
fn tether_sim_serves_a_leader_on_vcan0_in_lock_step() {
    if std::env::var("TETHER_VCAN").as_deref() != Ok("1") {
        eprintln!("skipped: needs vcan0; run under tests/vcan/run.sh (sets TETHER_VCAN=1)");
        return;
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_tether-sim"))
        .args(["--rig", "leader", "--bus", "vcan0", "--mode", "lock-step"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("tether-sim starts");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(
        line.trim(),
        "tether-sim: leader on vcan0 ready (6 drives, lock-step)"
    );

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let bus = SocketCanBus::open("vcan0").unwrap();
        let mut m = Master::<8>::new();
        for id in 1..=6 {
            m.add_node(node(id), None).unwrap();
        }
        for id in 1..=6 {
            sdo_write(&bus, &mut m, id, 0x1006, &1000u32.to_le_bytes()).await;
        }
        m.nmt(NmtCommand::Start, Target::All);
        flush(&bus, &mut m).await;
        for _ in 0..20 {
            m.sync_now();
            flush(&bus, &mut m).await;
            let mut tpdos = 0;
            while tpdos < 12 {
                let id = standard_raw(recv(&bus).await.id()).unwrap_or(0);
                tpdos += usize::from(matches!(id, 0x181..=0x186 | 0x281..=0x286));
            }
        }
    });

    let pid = child.id().to_string();
    let killed = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(killed.success());
    let mut rest = String::new();
    for l in out.lines() {
        rest += &l.unwrap();
        rest.push('\n');
    }
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(0),
        "clean exit on SIGTERM; stdout: {rest}"
    );
    assert!(
        rest.contains("tether-sim: leader summary: 200 steps"),
        "{rest}"
    );
    assert!(rest.contains(" 20 SYNCs"), "{rest}");
}

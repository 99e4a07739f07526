//! `tether gen dbc|eds`: the bus descriptions, generated from the code that drives the bus.
//!
//! - `dbc`: one DBC per rig bus of a run configuration, for python-can / cantools
//!   monitoring, from the PDO layout and unit scaling the host uses. The rig bus
//!   configurations are built as `tether demo` / `tether run` build them: the plant's
//!   transmission and rest state give the position scaling ([`rig_bus_from_plant`], the
//!   same function), the simulator file the node ids and encoder resolution, and the drive
//!   firmware's own object dictionary the rated current and torque (0x6075/0x6076) that
//!   bring-up reads.
//! - `eds`: the drive's EDS (CiA 306), from the firmware's object dictionary and power-on
//!   values (`tether_firmware_sim::eds`).
//!
//! ```sh
//! cargo run -p tether-cli -- gen dbc --out-dir docs/dbc     # leader.dbc, follower.dbc
//! cargo run -p tether-cli -- gen dbc --config config/vcan.toml --out-dir /tmp/dbc
//! cargo run -p tether-cli -- gen eds -o docs/eds/tether-drive.eds
//! ```

use std::path::Path;

use anyhow::{anyhow, Context as _};
use tether_drivers::cia402::dbc::{Dbc, DbcSpec, Rating};
use tether_drivers::cia402::RigBusConfig;
use tether_firmware_sim::drive::Fault;
use tether_firmware_sim::sim::config::{BuiltRig, SimRigConfig};
use tether_firmware_sim::sim::rig::SimRig;
use tether_hal::axis::AxisKind;
use tether_models::plant::Plant;

use crate::config::{rig_bus_from_plant, RigSection, RunConfig};

/// The command that regenerates the committed files.
const REGENERATE: &str = "cargo run -p tether-cli -- gen dbc --out-dir docs/dbc";

/// Every fault the drive firmware reports, for the EMCY manufacturer value table.
fn faults() -> [Fault; 5] {
    // The match fails to compile when a fault is added without being listed here.
    let all = [
        Fault::OverCurrent,
        Fault::Supply,
        Fault::FollowingError,
        Fault::Encoder,
        Fault::Sensor,
    ];
    for f in all {
        match f {
            Fault::OverCurrent
            | Fault::Supply
            | Fault::FollowingError
            | Fault::Encoder
            | Fault::Sensor => {}
        }
    }
    all
}

fn emcy_tags() -> Vec<([u8; 5], String)> {
    faults()
        .into_iter()
        .map(|f| {
            let b = f.manufacturer_bytes();
            let tag = String::from_utf8_lossy(&b).into_owned();
            (b, format!("{tag}: {f:?}"))
        })
        .collect()
}

/// Ratings as the drive firmware serves them (what bring-up reads over SDO).
fn ratings<P: Plant>(rig: &SimRig<P>) -> anyhow::Result<Vec<Rating>> {
    rig.drives()
        .iter()
        .map(|d| {
            let od = d.node().od();
            let read = |index: u16| {
                od.raw(index, 0)
                    .map_err(|e| anyhow!("drive object 0x{index:04X}: {e:?}"))
            };
            Ok(Rating {
                current_ma: read(0x6075)?,
                torque_mnm: read(0x6076)?,
            })
        })
        .collect()
}

/// One rig bus as `tether` builds it, with the drives' ratings.
fn rig_bus<P: Plant>(
    cfg: &RunConfig,
    name: &str,
    kind: AxisKind,
    section: &RigSection,
    sim: &SimRigConfig,
    rig: &SimRig<P>,
) -> anyhow::Result<(RigBusConfig, Vec<Rating>)> {
    // Soft limits do not enter the DBC (signal ranges are the wire ranges); any valid pair.
    let limits = [(-1e3, 1e3); 6];
    let bus = rig_bus_from_plant(
        name,
        rig.plant(),
        kind,
        sim.file.node_ids,
        sim.file.encoder_counts_per_rev,
        limits,
        section.max_step,
        cfg.mode(),
        cfg.run.period_us,
        cfg.pacing(),
    );
    Ok((bus, ratings(rig)?))
}

/// The DBC texts of both rigs of the run configuration at `path`, labelled `label` in the
/// files: `[(rig name, text)]`.
fn generate(path: &Path, label: &str) -> anyhow::Result<Vec<(String, String)>> {
    let cfg = RunConfig::load(path)?;
    let mut out = Vec::new();
    for (name, section) in [("leader", &cfg.leader), ("follower", &cfg.follower)] {
        let sim_path = cfg.resolve(&section.sim);
        let sim = SimRigConfig::load(&sim_path).map_err(|e| anyhow!("{e}"))?;
        let built = sim.build().map_err(|e| anyhow!("{e}"))?;
        let (bus, ratings, prefix) = match (name, &built) {
            ("leader", BuiltRig::Leader(rig)) => {
                let (b, r) = rig_bus(&cfg, name, AxisKind::Linear, section, &sim, rig)?;
                (b, r, "leg")
            }
            ("follower", BuiltRig::Follower(rig)) => {
                let (b, r) = rig_bus(&cfg, name, AxisKind::Rotary, section, &sim, rig)?;
                (b, r, "joint")
            }
            _ => {
                return Err(anyhow!(
                    "{}: key `{name}.sim`: {} describes the other rig",
                    path.display(),
                    sim_path.display()
                ))
            }
        };
        let names: Vec<String> = (1..=bus.axes.len())
            .map(|i| format!("{prefix}{i}"))
            .collect();
        let mut spec = DbcSpec::new(&bus, &names, &ratings);
        spec.bitrate_bit_s = Some(section.bitrate_bit_s.round() as u32);
        spec.emcy_tags = emcy_tags();
        spec.notes = vec![
            format!(
                "Source: run configuration {label}, rig file {} (paths relative to the \
                 configuration); ratings from the drive firmware's object dictionary.",
                section.sim.display()
            ),
            format!("Regenerate: {REGENERATE}"),
        ];
        let dbc = Dbc::build(&spec).with_context(|| format!("the {name} DBC"))?;
        out.push((name.to_string(), dbc.render()));
    }
    Ok(out)
}

/// `tether gen dbc`: the DBC of each rig bus of the run configuration at `config`, into
/// `out_dir/<rig>.dbc`, or to standard output.
pub fn write_dbc(config: &Path, out_dir: Option<&Path>) -> anyhow::Result<()> {
    let label = config.display().to_string();
    for (rig, text) in generate(config, &label)? {
        match out_dir {
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create {}", dir.display()))?;
                let file = dir.join(format!("{rig}.dbc"));
                std::fs::write(&file, &text)
                    .with_context(|| format!("cannot write {}", file.display()))?;
                eprintln!("tether: wrote {}", file.display());
            }
            None => print!("{text}"),
        }
    }
    Ok(())
}

/// `tether gen eds`: the drive's EDS (CiA 306), generated from its object dictionary, into
/// `out`, or to standard output.
pub fn write_eds(out: Option<&Path>) -> anyhow::Result<()> {
    let text = tether_firmware_sim::eds::drive_eds()
        .map_err(|e| anyhow!("cannot generate the EDS: {e}"))?;
    match out {
        Some(path) => {
            std::fs::write(path, &text)
                .with_context(|| format!("cannot write {}", path.display()))?;
            eprintln!("tether: wrote {}", path.display());
        }
        None => {
            use std::io::Write as _;
            std::io::stdout()
                .lock()
                .write_all(text.as_bytes())
                .context("cannot write standard output")?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    #[test]
    fn committed_dbc_files_are_what_the_code_generates() {
        let generated = generate(&root().join("config/demo.toml"), "config/demo.toml").unwrap();
        assert_eq!(generated.len(), 2);
        for (rig, text) in generated {
            let path = root().join(format!("docs/dbc/{rig}.dbc"));
            let committed = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                committed == text,
                "{} is out of date with the PDO layout / rig scaling (or missing).\n\
                 Regenerate from the repository root with\n    {REGENERATE}\n\
                 then review the diff and commit it.",
                path.display()
            );
        }
    }

    #[test]
    fn the_vcan_configuration_describes_the_same_buses() {
        // Same rigs, mode and cycle; only the transport differs, and a DBC has no transport.
        let demo = generate(&root().join("config/demo.toml"), "X").unwrap();
        let vcan = generate(&root().join("config/vcan.toml"), "X").unwrap();
        assert_eq!(demo, vcan);
    }

    #[test]
    fn ratings_are_the_firmware_values_bring_up_reads() {
        let generated = generate(&root().join("config/demo.toml"), "X").unwrap();
        let leader = &generated[0].1;
        // Stewart motor: 3.4 A rated → 0.0034 A per permille of 0x6078.
        assert!(
            leader.contains("SG_ leg1_current_a : 16|16@1- (0.0034,0)"),
            "{leader}"
        );
        let follower = &generated[1].1;
        assert!(follower.contains("SG_ joint1_current_a : 16|16@1- (0.006,0)"));
        assert!(follower.contains("SG_ joint4_current_a : 16|16@1- (0.003,0)"));
    }

    #[test]
    fn a_wrong_rig_file_is_an_error_naming_the_key() {
        let dir = std::env::temp_dir().join(format!("tether-gen-dbc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = std::fs::read_to_string(root().join("config/demo.toml"))
            .unwrap()
            .replace("../rigs/", &format!("{}/rigs/", root().display()))
            .replace("leader-sim.toml", "FOLLOWER")
            .replace("follower-sim.toml", "leader-sim.toml")
            .replace("FOLLOWER", "follower-sim.toml");
        let path = dir.join("swapped.toml");
        std::fs::write(&path, text).unwrap();
        let e = generate(&path, "swapped").unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).ok();
        assert!(e.contains("key `leader.sim`"), "{e}");
    }
}

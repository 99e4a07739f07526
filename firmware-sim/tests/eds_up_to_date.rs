//! The committed EDS `docs/eds/tether-drive.eds` is what `DRIVE_OBJECTS` generates today.
//!
//! On a mismatch, regenerate (the failure message says how), review the diff, commit.
//! `TETHER_BLESS=1 cargo test -p tether-firmware-sim --test eds_up_to_date` rewrites the
//! file instead of failing.

use std::path::PathBuf;

use tether_firmware_sim::eds::{drive_eds, REGENERATE_COMMAND};

fn committed_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/eds/tether-drive.eds")
}

#[test]
fn committed_eds_matches_the_object_table() {
    let fresh = drive_eds().expect("DRIVE_OBJECTS makes a valid EDS");
    let path = committed_path();
    if std::env::var_os("TETHER_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &fresh).expect("write the EDS");
        eprintln!("TETHER_BLESS=1: wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {}: {e}\nGenerate it (from the workspace root): {REGENERATE_COMMAND}",
            path.display()
        )
    });
    if committed == fresh {
        return;
    }
    let first_diff = committed
        .lines()
        .zip(fresh.lines())
        .position(|(a, b)| a != b)
        .unwrap_or_else(|| committed.lines().count().min(fresh.lines().count()));
    let show = |text: &str| {
        text.lines()
            .nth(first_diff)
            .unwrap_or("<end of file>")
            .to_owned()
    };
    panic!(
        "docs/eds/tether-drive.eds is stale: DRIVE_OBJECTS changed since it was generated.\n\
         first difference at line {}:\n  committed: {}\n  generated: {}\n\
         Regenerate from the workspace root with\n  {REGENERATE_COMMAND}\n\
         (or TETHER_BLESS=1 cargo test -p tether-firmware-sim --test eds_up_to_date), \
         review the diff and commit it.",
        first_diff + 1,
        show(&committed),
        show(&fresh),
    );
}

//! Every seed of `fuzz/corpus/<target>/` and every kept reproducer `fuzz/regressions/<target>-*`
//! through its target's harness, on stable, in the normal test suite: a fix that a
//! regression once caught stays fixed without a nightly toolchain or a fuzzing run.

use std::path::{Path, PathBuf};

use tether_fuzz_harness::targets::ALL;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files_in(dir: &Path, keep: impl Fn(&str) -> bool) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = entries
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.is_file())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(&keep))
        .collect();
    v.sort();
    v
}

fn replay(target: &str, run: fn(&[u8]), files: &[PathBuf]) {
    for f in files {
        let data = std::fs::read(f).expect("readable input");
        let outcome = std::panic::catch_unwind(|| run(&data));
        assert!(
            outcome.is_ok(),
            "{target}: {} broke an invariant",
            f.display()
        );
    }
}

#[test]
fn every_kept_regression_passes() {
    let dir = fuzz_dir().join("regressions");
    let mut replayed = 0;
    for (target, run) in ALL {
        let files = files_in(&dir, |n| n.starts_with(&format!("{target}-")));
        replay(target, *run, &files);
        replayed += files.len();
    }
    let kept = files_in(&dir, |_| true).len();
    assert_eq!(replayed, kept, "a regression file names no target");
    assert!(
        kept >= 6,
        "{kept} regression files: the six kept ones went missing"
    );
}

#[test]
fn every_corpus_seed_passes() {
    for (target, run) in ALL {
        let files = files_in(&fuzz_dir().join("corpus").join(target), |_| true);
        assert!(!files.is_empty(), "{target}: no corpus seeds");
        replay(target, *run, &files);
    }
}

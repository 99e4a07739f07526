//! What the `tether` binary tests share: a run configuration and the four rig files copied
//! into a temporary folder (so a test can break any of them), and running the binary.

#![allow(dead_code)] // each test file uses its own part

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Run `tether` with `args` from the repository root; its output.
pub fn run_tether(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tether"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("tether runs")
}

/// A configuration in a folder of its own: `run.toml` (config/demo.toml with its rig
/// paths pointing here and `output_dir = "out"`), `leader-sim.toml`, `follower-sim.toml`,
/// `leader.toml`, `follower.toml`.
pub struct Setup {
    /// The folder.
    pub dir: tempfile::TempDir,
    /// `run.toml`.
    pub config: PathBuf,
    /// The output folder a run makes (the config's and `--out`).
    pub out: PathBuf,
}

impl Setup {
    /// The committed demo configuration, edited by `edit`.
    pub fn new(edit: impl FnOnce(&str) -> String) -> Setup {
        let dir = tempfile::tempdir().expect("temp dir");
        for f in [
            "leader-sim.toml",
            "follower-sim.toml",
            "leader.toml",
            "follower.toml",
        ] {
            std::fs::copy(root().join("rigs").join(f), dir.path().join(f)).expect("copy rig");
        }
        let text = std::fs::read_to_string(root().join("config/demo.toml")).expect("demo.toml");
        let text = text
            .replace("../rigs/", "")
            .replace("output_dir = \"../out/demo\"", "output_dir = \"out\"");
        assert!(
            text.contains("output_dir = \"out\""),
            "config/demo.toml changed shape"
        );
        let config = dir.path().join("run.toml");
        std::fs::write(&config, edit(&text)).expect("write run.toml");
        let out = dir.path().join("out");
        Setup { dir, config, out }
    }

    /// Edit one of the copied rig files.
    pub fn with_file(self, name: &str, edit: impl FnOnce(&str) -> String) -> Setup {
        let p = self.dir.path().join(name);
        let text = std::fs::read_to_string(&p).expect("rig file");
        let edited = edit(&text);
        assert_ne!(edited, text, "{name}: the edit changed nothing");
        std::fs::write(&p, edited).expect("write rig file");
        self
    }

    /// Edit `leader-sim.toml`.
    pub fn with_leader_sim(self, edit: impl FnOnce(&str) -> String) -> Setup {
        self.with_file("leader-sim.toml", edit)
    }

    /// Edit `follower-sim.toml`.
    pub fn with_follower_sim(self, edit: impl FnOnce(&str) -> String) -> Setup {
        self.with_file("follower-sim.toml", edit)
    }

    /// Edit `leader.toml` (the Stewart plant).
    pub fn with_leader_plant(self, edit: impl FnOnce(&str) -> String) -> Setup {
        self.with_file("leader.toml", edit)
    }

    /// `run.toml` as a string.
    pub fn config_str(&self) -> &str {
        self.config.to_str().expect("UTF-8 temp path")
    }

    /// The output folder as a string.
    pub fn out_str(&self) -> &str {
        self.out.to_str().expect("UTF-8 temp path")
    }

    /// `demo --quiet --config run.toml --out out`.
    pub fn demo_args(&self) -> Vec<&str> {
        vec![
            "demo",
            "--quiet",
            "--config",
            self.config_str(),
            "--out",
            self.out_str(),
        ]
    }
}

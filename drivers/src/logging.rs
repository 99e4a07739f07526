//! The log subscriber the binaries install: human-readable lines on stderr, filtered by
//! `RUST_LOG` (tracing's `EnvFilter` syntax) or, without it, by how many `-v` were given.
//! The libraries only emit events (`tracing`); installing a subscriber is the binary's call.

use tracing_subscriber::EnvFilter;

/// The filter for `verbosity` `-v` flags: warnings only by default, then info, debug, trace.
pub fn default_filter(verbosity: u8) -> &'static str {
    match verbosity {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    }
}

/// Install the stderr subscriber for the binary `program`. `RUST_LOG` wins over
/// `verbosity`; a `RUST_LOG` that does not parse is said once and the default used.
pub fn init(program: &str, verbosity: u8) {
    let fallback = || EnvFilter::new(default_filter(verbosity));
    let filter = match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.trim().is_empty() => EnvFilter::try_new(&spec).unwrap_or_else(|e| {
            eprintln!("{program}: RUST_LOG=`{spec}` is not a log filter ({e}); using `-v` levels");
            fallback()
        }),
        _ => fallback(),
    };
    // Colours only on a terminal: logs captured to files stay plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    // A second call (a test that runs two commands in one process) keeps the first.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_v_means_more_detail() {
        let levels: Vec<_> = (0..5).map(default_filter).collect();
        assert_eq!(levels, ["warn", "info", "debug", "trace", "trace"]);
        for l in levels {
            assert!(EnvFilter::try_new(l).is_ok());
        }
    }
}

//! `tether-eds`: write the drive's EDS (CiA 306), generated from `DRIVE_OBJECTS`.
//!
//! ```sh
//! cargo run -p tether-firmware-sim --bin tether-eds > docs/eds/tether-drive.eds
//! cargo run -p tether-firmware-sim --bin tether-eds -- -o docs/eds/tether-drive.eds
//! ```

use std::io::Write;
use std::process::ExitCode;

const USAGE: &str = "usage: tether-eds [-o FILE]   (default: standard output)";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = match args.as_slice() {
        [] => None,
        [flag, path] if flag == "-o" || flag == "--output" => Some(path.clone()),
        [flag] if flag == "-h" || flag == "--help" => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        _ => {
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    let text = match tether_firmware_sim::eds::drive_eds() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("tether-eds: cannot generate the EDS: {e}");
            return ExitCode::FAILURE;
        }
    };
    let written = match &out {
        Some(path) => std::fs::write(path, &text),
        None => std::io::stdout().lock().write_all(text.as_bytes()),
    };
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let to = out.as_deref().unwrap_or("standard output");
            eprintln!("tether-eds: cannot write {to}: {e}");
            ExitCode::FAILURE
        }
    }
}

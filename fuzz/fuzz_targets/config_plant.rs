//! The `config_plant` fuzz target: the harness is `tether_fuzz_harness::targets::config_plant`, shared
//! with the replay of the corpus and regressions in the normal test suite.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tether_fuzz_harness::targets::config_plant::run(data));

//! The `sdo_client` fuzz target: the harness is `tether_fuzz_harness::targets::sdo_client`, shared
//! with the replay of the corpus and regressions in the normal test suite.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tether_fuzz_harness::targets::sdo_client::run(data));

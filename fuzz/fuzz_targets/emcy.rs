//! The `emcy` fuzz target: the harness is `tether_fuzz_harness::targets::emcy`, shared
//! with the replay of the corpus and regressions in the normal test suite.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tether_fuzz_harness::targets::emcy::run(data));

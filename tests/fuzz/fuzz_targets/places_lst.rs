#![no_main]
//! Fuzz target `places_lst`: see `tests/fuzz/harness.rs`.

#[path = "../harness.rs"]
#[allow(dead_code)]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::places_lst(data));

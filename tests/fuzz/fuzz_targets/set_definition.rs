#![no_main]
//! Fuzz target `set_definition`: see `tests/fuzz/harness.rs`.

#[path = "../harness.rs"]
#[allow(dead_code)]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::set_definition(data));

#![no_main]
//! Fuzz target `key_table`: see `tests/fuzz/harness.rs`.

#[path = "../harness.rs"]
#[allow(dead_code)]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::key_table(data));

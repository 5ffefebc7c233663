//! Fuzz target `record`: its body is `shared::run::fuzz::record`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::record(data));

//! Fuzz target `chart`: its body is `shared::run::fuzz::chart`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::chart(data));

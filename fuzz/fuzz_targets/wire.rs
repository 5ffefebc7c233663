//! Fuzz target `wire`: its body is `shared::run::fuzz::wire`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::wire(data));

//! Fuzz target `map_image`: its body is `shared::run::fuzz::map_image`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shared::run::fuzz::map_image(data));

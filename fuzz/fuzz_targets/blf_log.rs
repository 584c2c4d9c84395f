#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| sideslip::fuzzing::blf_log(data));

//! BOP results CSV lines.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = copycell_perception::bop_csv::parse(&String::from_utf8_lossy(data));
});

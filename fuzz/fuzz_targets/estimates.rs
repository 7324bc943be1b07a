//! Estimate files of every kind, recognised by name and content: BOP CSV, CosyPose JSON,
//! assembly-scene/1, layout entries; and libraries.
#![no_main]
use std::path::Path;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for name in ["t.csv", "t.json", "-"] {
        let _ = copycell_perception::input_file::parse_estimates(&text, Path::new(name));
    }
    let _ = copycell_perception::cosypose::parse(&text);
    for name in ["objects.toml", "models_info.json"] {
        let _ = copycell_perception::library_file::parse_library(&text, Path::new(name), 700.0);
    }
});

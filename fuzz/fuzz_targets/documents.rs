//! The interchange documents and the configuration: scene, plan, camera, cell.toml.
#![no_main]
use std::path::Path;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = copycell_model::Scene::from_json_str(&text);
    let _ = copycell_model::Plan::from_json_str(&text);
    let _ = copycell_model::Camera::from_json_str(&text);
    let _ = copycell_config::CellConfig::from_str(&text, Path::new("/nonexistent/cell.toml"), &Default::default());
});

//! The RTDE codec as a controller or a client reads it: a byte stream framed into packages,
//! each decoded both ways, and data decoded against a recipe of every wire type.
#![no_main]
use copycell_rtde::{Framer, FromController, Recipe, ToController, WireType};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut framer = Framer::default();
    framer.push(data);
    let recipe = Recipe { id: 1, fields: WireType::ALL.iter().map(|t| (t.name().to_string(), *t)).collect() };
    while let Ok(Some(p)) = framer.next_package() {
        let _ = ToController::from_package(&p);
        if let Ok(FromController::Data { fields, .. }) = FromController::from_package(&p) {
            let _ = recipe.decode(&fields);
        }
    }
});

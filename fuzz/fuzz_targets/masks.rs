//! Foreground mask images (PGM), read for a small camera image.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let camera = copycell_model::Camera {
        t_world_camera: nalgebra::IsometryMatrix3::identity(),
        k: nalgebra::Matrix3::new(20.0, 0.0, 8.0, 0.0, 20.0, 6.0, 0.0, 0.0, 1.0),
        width: 16,
        height: 12,
    };
    if let Ok(image) = copycell_perception::mask_image::parse_pgm(data) {
        let _ = copycell_perception::mask_image::foreground(&image, &camera);
    }
});

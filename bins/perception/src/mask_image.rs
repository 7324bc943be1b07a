//! The target image's foreground mask, as a segmentation tool writes it: a greyscale PGM
//! (`P5` binary or `P2` text, any `maxval`) of the target image's size, where a pixel above
//! half of `maxval` shows the structure and one at or below it the empty table.
//!
//! The planner keeps the mask on a grid of cells ([`Foreground`]): the smallest cell of at
//! least [`MIN_CELL_PX`] pixels that fits one shared-memory message, each cell foreground
//! when more than half of its pixels inside the image are.

use std::path::Path;

use copycell_model::{Camera, FileError, Foreground, InputError};

use crate::input_file::read_bytes;

/// The finest mask cell (pixels): a few millimetres on a primitive at arm's length.
pub const MIN_CELL_PX: u32 = 4;

/// A greyscale image, row-major from the top left.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GrayImage {
    pub width: u32,
    pub height: u32,
    pub maxval: u16,
    pub pixels: Vec<u16>,
}

/// Parses a PGM file (`P5` or `P2`).
pub fn parse_pgm(bytes: &[u8]) -> Result<GrayImage, InputError> {
    let mut at = 0usize;
    let magic = token(bytes, &mut at).ok_or_else(|| InputError::whole("empty: expected a PGM image (P5 or P2)"))?;
    let binary = match magic {
        b"P5" => true,
        b"P2" => false,
        _ => return Err(InputError::field("magic", "is not P5 or P2: the mask must be a greyscale PGM image")),
    };
    let mut number = |field: &str, max: u64| -> Result<u64, InputError> {
        let t = token(bytes, &mut at).ok_or_else(|| InputError::field(field, "is missing"))?;
        let v: u64 = std::str::from_utf8(t).ok().and_then(|s| s.parse().ok()).ok_or_else(|| {
            InputError::field(field, format!("`{}` is not a whole number", String::from_utf8_lossy(t)))
        })?;
        if v == 0 || v > max {
            return Err(InputError::field(field, format!("{v} is not within 1..={max}")));
        }
        Ok(v)
    };
    let width = number("width", 1 << 15)? as u32;
    let height = number("height", 1 << 15)? as u32;
    let maxval = number("maxval", u64::from(u16::MAX))? as u16;
    let count = width as usize * height as usize;
    if count > bytes.len() {
        return Err(InputError::field(
            "pixels",
            format!("a {width}×{height} image needs more than the file's {} bytes", bytes.len()),
        ));
    }
    let pixels = if binary {
        // Exactly one whitespace byte after maxval, then the raster.
        at += 1;
        let size = if maxval > 255 { 2 } else { 1 };
        let raster = bytes.get(at..).unwrap_or(&[]);
        if raster.len() < count * size {
            return Err(InputError::field(
                "pixels",
                format!("{} bytes of raster, a {width}×{height} image needs {}", raster.len(), count * size),
            ));
        }
        if size == 1 {
            raster[..count].iter().map(|&b| u16::from(b)).collect()
        } else {
            raster[..count * 2].chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect()
        }
    } else {
        let mut pixels = Vec::with_capacity(count);
        for i in 0..count {
            let t = token(bytes, &mut at).ok_or_else(|| {
                InputError::field("pixels", format!("{i} values, a {width}×{height} image needs {count}"))
            })?;
            let v: u16 =
                std::str::from_utf8(t).ok().and_then(|s| s.parse().ok()).filter(|v| *v <= maxval).ok_or_else(|| {
                    InputError::field(
                        "pixels",
                        format!("value {i} `{}` is not within 0..={maxval}", String::from_utf8_lossy(t)),
                    )
                })?;
            pixels.push(v);
        }
        pixels
    };
    if let Some(bad) = pixels.iter().position(|&v| v > maxval) {
        return Err(InputError::field("pixels", format!("pixel {bad} is {}, above maxval {maxval}", pixels[bad])));
    }
    Ok(GrayImage { width, height, maxval, pixels })
}

/// The next whitespace-separated token of a PGM header, skipping `#` comments.
fn token<'a>(bytes: &'a [u8], at: &mut usize) -> Option<&'a [u8]> {
    loop {
        while bytes.get(*at).is_some_and(|b| b.is_ascii_whitespace()) {
            *at += 1;
        }
        if bytes.get(*at) == Some(&b'#') {
            while bytes.get(*at).is_some_and(|&b| b != b'\n') {
                *at += 1;
            }
            continue;
        }
        break;
    }
    let start = *at;
    while bytes.get(*at).is_some_and(|b| !b.is_ascii_whitespace() && *b != b'#') {
        *at += 1;
    }
    (*at > start).then(|| &bytes[start..*at])
}

/// The mask grid of `image`, which must be `camera`'s image size.
pub fn foreground(image: &GrayImage, camera: &Camera) -> Result<Foreground, InputError> {
    if (image.width, image.height) != (camera.width, camera.height) {
        return Err(InputError::field(
            "width",
            format!(
                "the mask is {}×{}, the target camera's image {}×{}",
                image.width, image.height, camera.width, camera.height
            ),
        ));
    }
    let cell = Foreground::cell_for(image.width, image.height, MIN_CELL_PX);
    let mut mask = Foreground::for_camera(camera, cell)?;
    let half = u32::from(image.maxval) / 2;
    for row in 0..mask.rows {
        for col in 0..mask.cols {
            let (x0, y0) = (col * cell, row * cell);
            let (x1, y1) = ((x0 + cell).min(image.width), (y0 + cell).min(image.height));
            let mut on = 0;
            for y in y0..y1 {
                let line = &image.pixels[(y * image.width) as usize..][..image.width as usize];
                on += line[x0 as usize..x1 as usize].iter().filter(|&&v| u32::from(v) > half).count();
            }
            let all = ((x1 - x0) * (y1 - y0)) as usize;
            mask.set(col, row, 2 * on > all);
        }
    }
    Ok(mask)
}

/// Reads a mask file for `camera`'s image.
pub fn read_mask(path: &Path, camera: &Camera, max_bytes: u64) -> Result<Foreground, FileError> {
    let bytes = read_bytes(path, max_bytes)?;
    parse_pgm(&bytes).and_then(|image| foreground(&image, camera)).map_err(|e| e.in_file(path))
}

/// `mask` as a binary PGM of its camera's image size (foreground 255, table 0): what
/// [`read_mask`] reads back into the same mask.
pub fn to_pgm(mask: &Foreground, width: u32, height: u32) -> Vec<u8> {
    let mut out = format!("P5\n{width} {height}\n255\n").into_bytes();
    for y in 0..height {
        for x in 0..width {
            out.push(if mask.get(x / mask.cell_px, y / mask.cell_px) { 255 } else { 0 });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{IsometryMatrix3, Matrix3};

    fn camera(width: u32, height: u32) -> Camera {
        Camera {
            t_world_camera: IsometryMatrix3::identity(),
            k: Matrix3::new(600.0, 0.0, 360.0, 0.0, 600.0, 270.0, 0.0, 0.0, 1.0),
            width,
            height,
        }
    }

    #[test]
    fn a_written_mask_reads_back_the_same() {
        let cam = camera(720, 540);
        let mut mask = Foreground::for_camera(&cam, 4).unwrap();
        for (c, r) in [(0, 0), (10, 5), (179, 134), (100, 100), (101, 100)] {
            mask.set(c, r, true);
        }
        let back = foreground(&parse_pgm(&to_pgm(&mask, 720, 540)).unwrap(), &cam).unwrap();
        assert_eq!(back, mask);
    }

    #[test]
    fn text_pgm_with_comments_and_a_cell_by_majority() {
        // An 8×4 image at 4 px cells: 2×1 cells. The left cell has 9 of 16 pixels on.
        let mut text = String::from("P2\n# a mask\n8 4\n# max\n15\n");
        for y in 0..4 {
            for x in 0..8 {
                let on = (x < 4 && (y < 2 || (y == 2 && x == 0))) || x == 7;
                text.push_str(if on { "15 " } else { "0 " });
            }
            text.push('\n');
        }
        let m = foreground(&parse_pgm(text.as_bytes()).unwrap(), &camera(8, 4)).unwrap();
        assert_eq!((m.cols, m.rows), (2, 1));
        assert!(m.get(0, 0), "9 of 16 pixels");
        assert!(!m.get(1, 0), "4 of 16 pixels");
    }

    #[test]
    fn bad_masks_name_their_field() {
        let field = |bytes: &[u8]| parse_pgm(bytes).unwrap_err().field;
        assert_eq!(parse_pgm(b"").unwrap_err().field, None);
        assert_eq!(field(b"P6\n1 1\n255\n\0").as_deref(), Some("magic"));
        assert_eq!(field(b"P5\n0 1\n255\n").as_deref(), Some("width"));
        assert_eq!(field(b"P5\n2 x\n255\n").as_deref(), Some("height"));
        assert_eq!(field(b"P5\n2 2\n70000\n").as_deref(), Some("maxval"));
        assert_eq!(field(b"P5\n2 2\n255\n\0\0\0").as_deref(), Some("pixels"));
        assert_eq!(field(b"P2\n2 1\n9\n3 10\n").as_deref(), Some("pixels"));
        assert_eq!(field(b"P5\n1 1\n300\n\x01\x2d").as_deref(), Some("pixels"), "301 > maxval 300");
        let e = foreground(&parse_pgm(b"P5\n2 2\n255\n\0\0\0\0").unwrap(), &camera(720, 540)).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("width"));
    }
}

//! Reading occupancy images (PNG, binary or plain PGM) into grey levels.
//!
//! The simulator reads the images itself rather than through `emslam-io`, so that
//! the dependency graph stays `core ← sim`; it needs only grey levels, row 0 at the
//! top, which is what [`super::World::from_occupancy_image`] takes.

use std::io::{BufReader, Cursor};
use std::path::Path;

use super::WorldError;

/// An 8-bit grey image, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct GrayImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Grey levels (0 black … 255 white), `pixels[row * width + col]`, row 0 on top.
    pub pixels: Vec<u8>,
}

/// Largest image accepted, in pixels: bigger is a mistake (or an attack), not a map.
const MAX_PIXELS: usize = 1 << 28;

/// Reads a PNG or a PGM (`P5` or `P2`) file into grey levels; colour is reduced to
/// luminance and alpha is ignored.
pub fn read_gray_image(path: &Path) -> Result<GrayImage, WorldError> {
    let bytes = std::fs::read(path).map_err(|e| WorldError::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    decode_gray_image(&bytes).map_err(|reason| WorldError::Image {
        path: path.to_path_buf(),
        reason,
    })
}

/// Decodes PNG or PGM bytes into grey levels; the error says what is wrong.
pub fn decode_gray_image(bytes: &[u8]) -> Result<GrayImage, String> {
    if bytes.starts_with(b"\x89PNG") {
        decode_png(bytes)
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        decode_pgm(bytes)
    } else {
        Err("not a PNG or PGM (P5/P2) image".into())
    }
}

fn decode_png(bytes: &[u8]) -> Result<GrayImage, String> {
    let mut decoder = png::Decoder::new(BufReader::new(Cursor::new(bytes)));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let size = reader
        .output_buffer_size()
        .ok_or("PNG too large to decode")?;
    if size > 4 * MAX_PIXELS {
        return Err(format!("PNG too large: {size} bytes"));
    }
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => return Err("palette PNG was not expanded".into()),
    };
    let mut pixels = Vec::with_capacity(width * height);
    for row in 0..height {
        let line = &buf[row * info.line_size..row * info.line_size + width * channels];
        for px in line.chunks_exact(channels) {
            pixels.push(match channels {
                1 | 2 => px[0],
                // Rec. 601 luma in integers: a map drawn in colour keeps its walls dark.
                _ => ((299 * px[0] as u32 + 587 * px[1] as u32 + 114 * px[2] as u32) / 1000) as u8,
            });
        }
    }
    Ok(GrayImage {
        width,
        height,
        pixels,
    })
}

fn decode_pgm(bytes: &[u8]) -> Result<GrayImage, String> {
    let binary = bytes.starts_with(b"P5");
    let mut pos = 2;
    let mut header = [0usize; 3];
    for value in &mut header {
        // Whitespace and `#` comments may sit between header fields.
        loop {
            match bytes.get(pos) {
                Some(b'#') => {
                    while bytes.get(pos).is_some_and(|&c| c != b'\n') {
                        pos += 1;
                    }
                }
                Some(c) if c.is_ascii_whitespace() => pos += 1,
                _ => break,
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        *value = std::str::from_utf8(&bytes[start..pos])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format!("bad PGM header at byte {start}"))?;
    }
    let [width, height, max_value] = header;
    if !(1..=255).contains(&max_value) {
        return Err(format!(
            "PGM max value {max_value} unsupported (need 1..=255)"
        ));
    }
    let n = width
        .checked_mul(height)
        .filter(|&n| n <= MAX_PIXELS)
        .ok_or("PGM too large")?;
    let scale = |v: usize| (v.min(max_value) * 255 / max_value) as u8;
    let pixels: Vec<u8> = if binary {
        // Exactly one whitespace byte ends the header.
        let data = bytes
            .get(pos + 1..pos + 1 + n)
            .ok_or("PGM data truncated")?;
        data.iter().map(|&v| scale(v as usize)).collect()
    } else {
        let text = std::str::from_utf8(&bytes[pos..]).map_err(|_| "PGM text not UTF-8")?;
        let values: Result<Vec<u8>, String> = text
            .split_ascii_whitespace()
            .take(n)
            .map(|t| {
                t.parse::<usize>()
                    .map(scale)
                    .map_err(|_| format!("bad PGM value {t:?}"))
            })
            .collect();
        let values = values?;
        if values.len() != n {
            return Err("PGM data truncated".into());
        }
        values
    };
    Ok(GrayImage {
        width,
        height,
        pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_and_plain_pgm() {
        let mut p5 = b"P5\n# a comment\n3 2\n255\n".to_vec();
        p5.extend_from_slice(&[0, 128, 255, 255, 0, 10]);
        let img = decode_gray_image(&p5).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels, vec![0, 128, 255, 255, 0, 10]);
        let p2 = b"P2 2 1 15\n0 15\n";
        assert_eq!(decode_gray_image(p2).unwrap().pixels, vec![0, 255]);
    }

    #[test]
    fn png_round_trip() {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 2, 2);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&[0, 0, 0, 255, 255, 255, 255, 0, 0, 10, 10, 10])
                .unwrap();
        }
        let img = decode_gray_image(&bytes).unwrap();
        assert_eq!(img.pixels, vec![0, 255, 76, 10]);
    }

    #[test]
    fn garbage_is_an_error() {
        assert!(decode_gray_image(b"hello").is_err());
        assert!(decode_gray_image(b"P5 3 3 255\n\x00").is_err());
        assert!(decode_gray_image(b"P5 99999999 99999999 255\n").is_err());
    }
}

//! PNG reading (any 8-bit-reducible greyscale or colour image, to one grey value per
//! pixel) and writing (8-bit grey or RGB), on top of the `png` crate.

use std::io::{self, Cursor};
use std::path::Path;

use super::{MAX_SIDE, MapError, UNKNOWN_PIXEL};

/// Decoded images larger than this are refused: a small, highly compressed PNG can
/// claim gigabytes of pixels.
const MAX_DECODED_BYTES: usize = 1 << 30;

pub(super) fn to_io(e: png::EncodingError) -> io::Error {
    match e {
        png::EncodingError::IoError(e) => e,
        other => io::Error::other(other),
    }
}

/// Writes an 8-bit PNG with `channels` samples per pixel, atomically.
pub(super) fn write(
    path: &Path,
    width: usize,
    height: usize,
    data: &[u8],
    color: png::ColorType,
    channels: usize,
) -> io::Result<()> {
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels));
    if expected != Some(data.len()) || width == 0 || height == 0 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{width} x {height} x {channels} image needs {expected:?} bytes, got {}",
                data.len()
            ),
        ));
    }
    let (Ok(w), Ok(h)) = (u32::try_from(width), u32::try_from(height)) else {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{width} x {height} is too large for PNG"),
        ));
    };
    crate::write_atomically(path, |file| {
        let mut encoder = png::Encoder::new(file, w, h);
        encoder.set_color(color);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(to_io)?;
        writer.write_image_data(data).map_err(to_io)?;
        writer.finish().map_err(to_io)
    })
}

/// Decodes a PNG to `(width, height, grey pixels)`. Colour is reduced to the mean
/// of the channels, as map_server does; a pixel that is not fully opaque is unknown
/// (205), as in map_server's trinary mode.
pub(super) fn decode(bytes: &[u8], path: &str) -> Result<(usize, usize, Vec<u8>), MapError> {
    let format = |message: String| MapError::Format {
        path: path.to_string(),
        message,
    };
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder
        .read_info()
        .map_err(|e| format(format!("bad PNG: {e}")))?;
    let (width, height) = reader.info().size();
    let (width, height) = (width as usize, height as usize);
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(format(format!(
            "PNG size {width} x {height} is outside 1..={MAX_SIDE} per side"
        )));
    }
    let size = reader
        .output_buffer_size()
        .filter(|&n| n <= MAX_DECODED_BYTES)
        .ok_or_else(|| format(format!("PNG of {width} x {height} is too large to decode")))?;
    let mut buf = vec![0u8; size];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| format(format!("bad or truncated PNG: {e}")))?;
    let (color, depth) = reader.output_color_type();
    if depth != png::BitDepth::Eight {
        return Err(format(format!(
            "PNG bit depth {depth:?} could not be reduced to 8"
        )));
    }
    let channels = match color {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(format("indexed PNG was not expanded".into()));
        }
    };
    let line = frame.line_size;
    if line < width * channels || buf.len() < line * height {
        return Err(format("PNG rows are shorter than the image width".into()));
    }
    let mut pixels = Vec::with_capacity(width * height);
    for row in buf.chunks_exact(line).take(height) {
        for px in row[..width * channels].chunks_exact(channels) {
            let value = match channels {
                1 => px[0],
                2 if px[1] < 255 => UNKNOWN_PIXEL,
                2 => px[0],
                4 if px[3] < 255 => UNKNOWN_PIXEL,
                _ => {
                    let sum: u32 = px[..3].iter().map(|&v| u32::from(v)).sum();
                    ((sum + 1) / 3) as u8
                }
            };
            pixels.push(value);
        }
    }
    Ok((width, height, pixels))
}

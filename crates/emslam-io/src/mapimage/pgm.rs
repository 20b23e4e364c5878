//! Netpbm greymaps: binary `P5` (written and read) and ASCII `P2` (read), 8-bit.

use super::{MAX_SIDE, MapError};

/// The encoded bytes of a binary PGM.
pub(super) fn encode_p5(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    let mut out = format!("P5\n{width} {height}\n255\n").into_bytes();
    out.extend_from_slice(pixels);
    out
}

/// A cursor over the header (and, for P2, the body) that skips whitespace and `#`
/// comments and counts lines for error messages.
struct Scanner<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl Scanner<'_> {
    fn skip_space_and_comments(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'#' {
                while let Some(&c) = self.bytes.get(self.pos) {
                    if c == b'\n' {
                        break;
                    }
                    self.pos += 1;
                }
            } else if b.is_ascii_whitespace() {
                if b == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The next unsigned decimal number, if there is one (saturating, so a huge
    /// value is still reported as too large rather than wrapping).
    fn number(&mut self) -> Option<u64> {
        self.skip_space_and_comments();
        let start = self.pos;
        let mut value: u64 = 0;
        while let Some(&b) = self.bytes.get(self.pos) {
            if !b.is_ascii_digit() {
                break;
            }
            value = value.saturating_mul(10).saturating_add(u64::from(b - b'0'));
            self.pos += 1;
        }
        if self.pos == start {
            return None;
        }
        // A number must end at whitespace, a comment or the end of the data.
        match self.bytes.get(self.pos) {
            None => Some(value),
            Some(&b) if b.is_ascii_whitespace() || b == b'#' => Some(value),
            Some(_) => None,
        }
    }
}

/// Decodes a P5 or P2 greymap into `(width, height, pixels)`, pixels scaled to 0..=255.
pub(super) fn decode(bytes: &[u8], path: &str) -> Result<(usize, usize, Vec<u8>), MapError> {
    let format = |message: String| MapError::Format {
        path: path.to_string(),
        message,
    };
    let ascii = match bytes.get(..2) {
        Some(b"P5") => false,
        Some(b"P2") => true,
        _ => return Err(format("not a PGM file (expected P5 or P2)".into())),
    };
    let mut s = Scanner {
        bytes,
        pos: 2,
        line: 1,
    };
    let mut header = [0u64; 3];
    for (slot, field) in header.iter_mut().zip(["width", "height", "maxval"]) {
        *slot = s.number().ok_or_else(|| {
            format(format!(
                "bad PGM header: expected {field} as a number (line {})",
                s.line
            ))
        })?;
    }
    let [width, height, maxval] = header;
    if width == 0 || height == 0 || width > MAX_SIDE as u64 || height > MAX_SIDE as u64 {
        return Err(format(format!(
            "PGM size {width} x {height} is outside 1..={MAX_SIDE} per side"
        )));
    }
    if !(1..=255).contains(&maxval) {
        return Err(format(format!(
            "PGM maxval {maxval} is not supported (only 8-bit, 1..=255)"
        )));
    }
    let (width, height, maxval) = (width as usize, height as usize, maxval as u32);
    let count = width * height;
    let scale = |v: u32| -> u8 {
        if maxval == 255 {
            v as u8
        } else {
            ((v * 255 + maxval / 2) / maxval) as u8
        }
    };
    let pixels = if ascii {
        // Every value takes at least two bytes ("0 "), which bounds the allocation by
        // the file size before a single value is read.
        if count > bytes.len() / 2 + 1 {
            return Err(format(format!(
                "truncated PGM: {count} pixels cannot fit in {} bytes",
                bytes.len()
            )));
        }
        let mut pixels = Vec::with_capacity(count);
        for i in 0..count {
            let line = {
                s.skip_space_and_comments();
                s.line
            };
            let v = s.number().ok_or_else(|| {
                if s.pos >= bytes.len() {
                    format(format!("truncated PGM: expected {count} values, found {i}"))
                } else {
                    MapError::Parse {
                        path: path.to_string(),
                        line,
                        message: format!("pixel {i}: expected a number"),
                    }
                }
            })?;
            if v > u64::from(maxval) {
                return Err(MapError::Parse {
                    path: path.to_string(),
                    line,
                    message: format!("pixel {i}: value {v} exceeds maxval {maxval}"),
                });
            }
            pixels.push(scale(v as u32));
        }
        pixels
    } else {
        // Exactly one whitespace byte separates the header from the raster.
        match bytes.get(s.pos) {
            Some(b) if b.is_ascii_whitespace() => s.pos += 1,
            _ => return Err(format("bad PGM header: no whitespace after maxval".into())),
        }
        let data = &bytes[s.pos..];
        if data.len() < count {
            return Err(format(format!(
                "truncated PGM: expected {count} bytes of pixels ({width} x {height}), found {}",
                data.len()
            )));
        }
        data[..count]
            .iter()
            .map(|&v| scale(u32::from(v).min(maxval)))
            .collect()
    };
    Ok((width, height, pixels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p5_round_trip_with_comments() {
        let px: Vec<u8> = (0..12).map(|i| (i * 20) as u8).collect();
        let bytes = encode_p5(4, 3, &px);
        assert_eq!(decode(&bytes, "a.pgm").unwrap(), (4, 3, px.clone()));
        let mut commented = b"P5 # made by hand\n4 # width\n 3\n255\n".to_vec();
        commented.extend_from_slice(&px);
        assert_eq!(decode(&commented, "a.pgm").unwrap(), (4, 3, px));
    }

    #[test]
    fn p2_with_maxval_scaling() {
        let text = b"P2\n# c\n3 2\n15\n0 15 7\n# mid comment\n15 0\n 8\n";
        let (w, h, px) = decode(text, "a.pgm").unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(px, vec![0, 255, 119, 255, 0, 136]);
    }

    #[test]
    fn malformed_files_are_errors() {
        for (bytes, needle) in [
            (&b"P6\n1 1\n255\n\0"[..], "not a PGM"),
            (b"P5\n", "width"),
            (b"P5\n2 x\n255\n", "height"),
            (b"P5\n0 5\n255\n", "outside"),
            (b"P5\n100001 1\n255\n", "outside"),
            (b"P5\n99999999999999999999999 1\n255\n", "outside"),
            (b"P5\n2 2\n65535\n", "maxval"),
            (b"P5\n2 2\n255\n\x01\x02\x03", "expected 4 bytes"),
            (b"P5\n2 2\n255", "no whitespace"),
            (b"P2\n2 2\n255\n1 2 3", "expected 4 values, found 3"),
            (b"P2\n2 2\n255\n1 2 300 4", "exceeds maxval"),
            (b"P2\n2 2\n255\n1 2\nq 4", "expected a number"),
            (b"P2\n60000 60000\n255\n1 2", "cannot fit"),
        ] {
            let e = decode(bytes, "bad.pgm").unwrap_err().to_string();
            assert!(e.starts_with("bad.pgm"), "{e}");
            assert!(e.contains(needle), "{needle}: {e}");
        }
        let e = decode(b"P2\n2 2\n255\n1 2\n300 4", "bad.pgm").unwrap_err();
        assert!(matches!(e, MapError::Parse { line: 5, .. }), "{e}");
    }
}

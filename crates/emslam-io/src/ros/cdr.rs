//! OMG CDR (classic, "XCDR1"), the wire format of ROS 2 messages in bags: a
//! 4-byte encapsulation header (`00 00` big-endian or `00 01` little-endian, then
//! two option bytes), then the fields in declaration order, each primitive aligned
//! to its own size (1, 2, 4 or 8 bytes) counted from the end of the header.
//! Strings are a `u32` length that counts a terminating NUL, the bytes, and the NUL;
//! sequences are a `u32` element count and the elements; fixed arrays have no count.
//!
//! [`CdrReader`] never reads past the buffer and never allocates more than the
//! buffer could hold (a sequence count is checked against the bytes left before
//! anything is reserved), so a corrupt message is an error, never a panic or a huge
//! allocation. [`CdrWriter`] writes little-endian CDR, as every ROS 2 middleware
//! does on the machines emslam runs on.

use std::fmt;

/// Encapsulation identifiers (the first two bytes of a message).
const CDR_BE: [u8; 2] = [0x00, 0x00];
const CDR_LE: [u8; 2] = [0x00, 0x01];

/// Why a message could not be decoded: what was wrong, at which byte.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CdrError {
    /// Byte offset in the message (including the 4-byte header) where it went wrong.
    pub offset: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.message)
    }
}

impl std::error::Error for CdrError {}

/// A cursor over one CDR-encoded message.
///
/// # Example
/// ```
/// use emslam_io::ros::cdr::{CdrReader, CdrWriter};
/// let mut w = CdrWriter::new();
/// w.u8(7);
/// w.f64(2.5); // aligned to 8 after the header
/// w.string("laser");
/// let bytes = w.into_bytes();
/// let mut r = CdrReader::new(&bytes)?;
/// assert_eq!((r.u8()?, r.f64()?, r.string()?), (7, 2.5, "laser"));
/// r.finish()?;
/// # Ok::<(), emslam_io::ros::cdr::CdrError>(())
/// ```
pub struct CdrReader<'a> {
    /// The whole message, header included.
    bytes: &'a [u8],
    /// Next byte to read, an index into `bytes`.
    pos: usize,
    little_endian: bool,
}

/// Offset of the first field: alignment counts from here.
const HEADER_BYTES: usize = 4;

impl<'a> CdrReader<'a> {
    /// A reader positioned after the encapsulation header of `message`.
    ///
    /// # Errors
    /// A message shorter than the header, or an encapsulation other than plain CDR
    /// (e.g. XCDR2 or parameter lists, which ROS 2 messages do not use).
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        let Some(header) = message.get(..HEADER_BYTES) else {
            return Err(CdrError {
                offset: 0,
                message: format!(
                    "{} bytes: shorter than the 4-byte CDR header",
                    message.len()
                ),
            });
        };
        let little_endian = match [header[0], header[1]] {
            CDR_LE => true,
            CDR_BE => false,
            other => {
                return Err(CdrError {
                    offset: 0,
                    message: format!(
                        "encapsulation {:02x} {:02x} is not plain CDR (00 00 or 00 01)",
                        other[0], other[1]
                    ),
                });
            }
        };
        Ok(CdrReader {
            bytes: message,
            pos: HEADER_BYTES,
            little_endian,
        })
    }

    /// Current offset in the message, header included.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn error(&self, message: impl Into<String>) -> CdrError {
        CdrError {
            offset: self.pos,
            message: message.into(),
        }
    }

    fn align(&mut self, size: usize) -> Result<(), CdrError> {
        let misalignment = (self.pos - HEADER_BYTES) % size;
        if misalignment != 0 {
            self.take(size - misalignment, "alignment padding")?;
        }
        Ok(())
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        if n > self.remaining() {
            return Err(self.error(format!(
                "message ends {} bytes into a {n}-byte {what}",
                self.remaining()
            )));
        }
        let slice = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CdrError> {
        self.align(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, what)?);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// A `uint8` / `byte` / `char`.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, "uint8")?[0])
    }

    /// An `int8`.
    pub fn i8(&mut self) -> Result<i8, CdrError> {
        Ok(self.u8()? as i8)
    }

    /// A `bool` (one byte, 0 or 1).
    pub fn bool(&mut self) -> Result<bool, CdrError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CdrError {
                offset: self.pos - 1,
                message: format!("bool byte is {v}, not 0 or 1"),
            }),
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array("uint32")?))
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array("int32")?))
    }

    /// A `uint64`.
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.array("uint64")?))
    }

    /// A `float32`.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.array("float32")?))
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array("float64")?))
    }

    /// A `string`: UTF-8, with its terminating NUL checked and dropped.
    pub fn string(&mut self) -> Result<&'a str, CdrError> {
        let start = self.pos;
        let len = self.u32()? as usize;
        if len == 0 {
            // Some writers encode "" as a zero length without the NUL.
            return Ok("");
        }
        let bytes = self.take(len, "string")?;
        let (&last, text) = bytes
            .split_last()
            .unwrap_or_else(|| unreachable!("len > 0"));
        if last != 0 {
            return Err(CdrError {
                offset: start,
                message: format!("string of {len} bytes does not end with NUL"),
            });
        }
        std::str::from_utf8(text).map_err(|e| CdrError {
            offset: start + 4 + e.valid_up_to(),
            message: "string is not UTF-8".into(),
        })
    }

    /// The element count of a sequence whose elements take at least
    /// `min_element_bytes` each, checked against the bytes left.
    pub fn sequence_len(&mut self, min_element_bytes: usize) -> Result<usize, CdrError> {
        let start = self.pos;
        let n = self.u32()? as usize;
        if n.saturating_mul(min_element_bytes.max(1)) > self.remaining() {
            return Err(CdrError {
                offset: start,
                message: format!(
                    "sequence of {n} elements does not fit in the {} bytes left",
                    self.remaining()
                ),
            });
        }
        Ok(n)
    }

    /// A `float32[]`.
    pub fn f32_sequence(&mut self) -> Result<Vec<f32>, CdrError> {
        let n = self.sequence_len(4)?;
        if n == 0 {
            return Ok(Vec::new());
        }
        self.align(4)?;
        let raw = self.take(4 * n, "float32 sequence")?;
        let le = self.little_endian;
        Ok(raw
            .chunks_exact(4)
            .map(|b| {
                let b = [b[0], b[1], b[2], b[3]];
                if le {
                    f32::from_le_bytes(b)
                } else {
                    f32::from_be_bytes(b)
                }
            })
            .collect())
    }

    /// Skips a sequence of `element_bytes`-sized primitives.
    pub fn skip_sequence(&mut self, element_bytes: usize) -> Result<(), CdrError> {
        let n = self.sequence_len(element_bytes)?;
        if n > 0 {
            self.align(element_bytes)?;
            self.take(n * element_bytes, "sequence")?;
        }
        Ok(())
    }

    /// Skips `n` values of `element_bytes` each (a fixed-size array).
    pub fn skip_array(&mut self, n: usize, element_bytes: usize) -> Result<(), CdrError> {
        self.align(element_bytes)?;
        self.take(n * element_bytes, "array")?;
        Ok(())
    }

    /// Checks that the message holds nothing but padding after the last field.
    ///
    /// Writers may pad a message to a multiple of 4 bytes (or 8), so up to 7 bytes
    /// may be left.
    pub fn finish(&self) -> Result<(), CdrError> {
        if self.remaining() >= 8 {
            return Err(self.error(format!(
                "{} bytes left after the last field: not this message type?",
                self.remaining()
            )));
        }
        Ok(())
    }
}

/// Little-endian CDR, with the encapsulation header `00 01 00 00`.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    bytes: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// An empty message (just the header).
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// An empty message with room for `bytes` of fields.
    pub fn with_capacity(bytes: usize) -> Self {
        let mut v = Vec::with_capacity(bytes + HEADER_BYTES);
        v.extend_from_slice(&[CDR_LE[0], CDR_LE[1], 0, 0]);
        CdrWriter { bytes: v }
    }

    fn align(&mut self, size: usize) {
        let misalignment = (self.bytes.len() - HEADER_BYTES) % size;
        if misalignment != 0 {
            self.bytes.resize(self.bytes.len() + size - misalignment, 0);
        }
    }

    /// A primitive of `N` bytes, aligned to `N`.
    fn put<const N: usize>(&mut self, le_bytes: [u8; N]) {
        self.align(N);
        self.bytes.extend_from_slice(&le_bytes);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }

    /// An `int8`.
    pub fn i8(&mut self, v: i8) {
        self.bytes.push(v as u8);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.bytes.push(u8::from(v));
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }

    /// A `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.put(v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }

    /// A `string` (length with the NUL, bytes, NUL).
    ///
    /// # Panics
    /// If `s` is longer than 4 GiB.
    pub fn string(&mut self, s: &str) {
        self.sequence_len(s.len() + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }

    /// The element count of a sequence; write the elements next.
    ///
    /// # Panics
    /// If `n` does not fit a `uint32`.
    pub fn sequence_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).expect("a CDR sequence holds at most 2^32 - 1 elements"));
    }

    /// A `float32[]`.
    pub fn f32_sequence(&mut self, values: &[f32]) {
        self.sequence_len(values.len());
        self.align(4);
        for v in values {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// An `int8[]`.
    pub fn i8_sequence(&mut self, values: &[i8]) {
        self.sequence_len(values.len());
        self.bytes.extend(values.iter().map(|&v| v as u8));
    }

    /// The message, header included.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(1);
        w.u32(2);
        w.u8(3);
        w.f64(4.0);
        let b = w.into_bytes();
        // header(4) u8(1) pad(3) u32(4) u8(1) pad(7) f64(8)
        assert_eq!(b.len(), 4 + 1 + 3 + 4 + 1 + 7 + 8);
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(&b[8..12], &2u32.to_le_bytes());
        assert_eq!(&b[20..28], &4.0f64.to_le_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8().unwrap(), 1);
        assert_eq!(r.u32().unwrap(), 2);
        assert_eq!(r.u8().unwrap(), 3);
        assert_eq!(r.f64().unwrap(), 4.0);
        assert_eq!(r.remaining(), 0);
        r.finish().unwrap();
    }

    #[test]
    fn big_endian_messages_read_the_same() {
        // header 00 00 (CDR_BE): int32 -2, then float64 1.5 aligned to 8.
        let mut b = vec![0, 0, 0, 0];
        b.extend_from_slice(&(-2i32).to_be_bytes());
        b.extend_from_slice(&[0; 4]);
        b.extend_from_slice(&1.5f64.to_be_bytes());
        b.extend_from_slice(&2u32.to_be_bytes());
        b.extend_from_slice(&0.25f32.to_be_bytes());
        b.extend_from_slice(&(-1.0f32).to_be_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.i32().unwrap(), -2);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.f32_sequence().unwrap(), vec![0.25, -1.0]);
    }

    #[test]
    fn strings_and_sequences_round_trip() {
        let mut w = CdrWriter::new();
        w.string("");
        w.string("base_link");
        w.f32_sequence(&[1.0, f32::INFINITY, f32::NAN]);
        w.i8_sequence(&[-1, 0, 100]);
        w.bool(true);
        let b = w.into_bytes();
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.string().unwrap(), "");
        assert_eq!(r.string().unwrap(), "base_link");
        let v = r.f32_sequence().unwrap();
        assert_eq!(v[..2], [1.0, f32::INFINITY]);
        assert!(v[2].is_nan());
        assert_eq!(r.sequence_len(1).unwrap(), 3);
        assert_eq!(
            [r.i8().unwrap(), r.i8().unwrap(), r.i8().unwrap()],
            [-1, 0, 100]
        );
        assert!(r.bool().unwrap());
        r.finish().unwrap();
    }

    #[test]
    fn corrupt_messages_are_errors_with_offsets() {
        assert_eq!(CdrReader::new(&[0, 1]).err().unwrap().offset, 0);
        let xcdr2 = CdrReader::new(&[0, 7, 0, 0]).err().unwrap();
        assert!(xcdr2.message.contains("not plain CDR"), "{xcdr2}");

        // A sequence count far beyond the message: refused before allocating.
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let b = w.into_bytes();
        let e = CdrReader::new(&b).unwrap().f32_sequence().unwrap_err();
        assert_eq!(e.offset, 4);
        assert!(e.message.contains("does not fit"), "{e}");

        // A string without its NUL, and one that is not UTF-8.
        let mut b = vec![0, 1, 0, 0];
        b.extend_from_slice(&3u32.to_le_bytes());
        b.extend_from_slice(b"abc");
        assert!(
            CdrReader::new(&b)
                .unwrap()
                .string()
                .unwrap_err()
                .message
                .contains("NUL")
        );
        let mut b = vec![0, 1, 0, 0];
        b.extend_from_slice(&3u32.to_le_bytes());
        b.extend_from_slice(&[0xff, 0xfe, 0]);
        assert!(
            CdrReader::new(&b)
                .unwrap()
                .string()
                .unwrap_err()
                .message
                .contains("UTF-8")
        );

        // Truncated in the middle of a float64.
        let mut w = CdrWriter::new();
        w.f64(1.0);
        let b = w.into_bytes();
        let e = CdrReader::new(&b[..8]).unwrap().f64().unwrap_err();
        assert!(e.message.contains("message ends"), "{e}");

        // A bool that is neither 0 nor 1.
        let e = CdrReader::new(&[0, 1, 0, 0, 2])
            .unwrap()
            .bool()
            .unwrap_err();
        assert_eq!(e.offset, 4);
    }

    #[test]
    fn trailing_data_beyond_padding_is_refused() {
        let mut w = CdrWriter::new();
        w.u32(1);
        w.u64(2);
        let b = w.into_bytes();
        let mut r = CdrReader::new(&b).unwrap();
        r.u32().unwrap();
        assert!(r.finish().is_err());
    }

    #[test]
    fn any_prefix_of_a_message_reads_without_panicking() {
        let mut w = CdrWriter::new();
        w.string("frame");
        w.f32_sequence(&[1.0; 5]);
        w.f64(3.0);
        let b = w.into_bytes();
        for n in 0..b.len() {
            let Ok(mut r) = CdrReader::new(&b[..n]) else {
                continue;
            };
            let _ = r
                .string()
                .and_then(|_| r.f32_sequence())
                .and_then(|_| r.f64());
        }
    }
}

//! Streaming: opening a (possibly compressed) log and handing out one record per
//! line, with the line number, without ever holding more than one line in memory.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::iter::FusedIterator;
use std::path::Path;

use super::parse::{Line, ParamState, parse_line, snap_to_f32};
use super::{CarmenError, Record};

/// Longest line accepted, bytes. The longest real message (a 10 000-beam laser) is
/// well under this; anything longer is corruption, and the cap bounds memory.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// Buffer size between the file (or decompressor) and the line splitter.
const BUFFER_BYTES: usize = 1 << 16;

/// A streaming CARMEN log reader: an iterator of [`Record`]s.
///
/// Blank lines and `#` comments are skipped and counted; well-formed messages of
/// other types (`SYNC`, `NEFF`, `RAWLASER1`, …) are skipped and counted per name
/// ([`CarmenReader::unknown_messages`]). A malformed line yields one
/// [`CarmenError::Parse`] and reading goes on with the next line, so a caller can
/// choose to skip bad lines; an I/O or decompression error is yielded once and ends
/// the iteration.
///
/// `PARAM` lines change how later laser lines are read (mounting offset, FLASER
/// angular resolution and field of view, no-return range); see the [module
/// docs](super).
///
/// # Example
/// ```
/// use emslam_io::carmen::{CarmenReader, Record};
/// let log = "# comment\nFLASER 2 1.5 2.5 0 0 0 0 0 0 10.0 host 0.0\nSYNC x\n";
/// let mut reader = CarmenReader::new(log.as_bytes(), "inline");
/// let Some(Ok(Record::Laser(laser))) = reader.next() else { panic!() };
/// assert_eq!(laser.scan.ranges, vec![1.5, 2.5]);
/// assert_eq!(laser.line, 2);
/// assert!(reader.next().is_none());
/// assert_eq!(reader.unknown_messages()["SYNC"], 1);
/// ```
pub struct CarmenReader<R: BufRead> {
    reader: R,
    source: String,
    buf: Vec<u8>,
    lines: usize,
    comments: usize,
    unknown: BTreeMap<String, usize>,
    params: ParamState,
    no_return_override: Option<f64>,
    compressed: bool,
    done: bool,
}

/// A record, and for lasers whether its no-return range is settled (see
/// [`Line::Record`]).
pub(super) type Item = (Record, bool);

impl<R: BufRead> CarmenReader<R> {
    /// A reader over uncompressed log text; `source_name` names it in errors.
    pub fn new(reader: R, source_name: impl Into<String>) -> Self {
        CarmenReader {
            reader,
            source: source_name.into(),
            buf: Vec::with_capacity(4096),
            lines: 0,
            comments: 0,
            unknown: BTreeMap::new(),
            params: ParamState::default(),
            no_return_override: None,
            compressed: false,
            done: false,
        }
    }

    /// Makes every laser reading use `range` (metres) as its no-return range,
    /// whatever the message or the `PARAM`s say; `None` restores the defaults.
    pub fn with_no_return_range(mut self, range: Option<f64>) -> Self {
        self.no_return_override = range.map(snap_to_f32);
        self
    }

    /// The name used in error messages (the path, for [`open`]).
    pub fn source_name(&self) -> &str {
        &self.source
    }

    /// Lines read so far.
    pub fn lines_read(&self) -> usize {
        self.lines
    }

    /// `#` comment lines read so far.
    pub fn comments(&self) -> usize {
        self.comments
    }

    /// Messages of types this reader does not interpret, by name, so far.
    pub fn unknown_messages(&self) -> &BTreeMap<String, usize> {
        &self.unknown
    }

    fn parse_error(&self, message: String) -> CarmenError {
        CarmenError::Parse {
            path: self.source.clone(),
            line: self.lines,
            message,
        }
    }

    fn read_error(&self, source: io::Error) -> CarmenError {
        if self.compressed {
            CarmenError::Decompress {
                path: self.source.clone(),
                line: self.lines + 1,
                message: source.to_string(),
            }
        } else {
            CarmenError::Io {
                path: self.source.clone(),
                source,
            }
        }
    }

    /// Reads the next line into `self.buf`, without its line ending.
    /// `Ok(None)` at the end; `Ok(Some(false))` for a line over [`MAX_LINE_BYTES`],
    /// whose rest has then been skipped.
    fn read_line(&mut self) -> io::Result<Option<bool>> {
        self.buf.clear();
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = (&mut self.reader)
            .take(limit)
            .read_until(b'\n', &mut self.buf)?;
        if n == 0 {
            return Ok(None);
        }
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
            if self.buf.last() == Some(&b'\r') {
                self.buf.pop();
            }
        } else if self.buf.len() > MAX_LINE_BYTES {
            self.buf.clear();
            loop {
                let available = self.reader.fill_buf()?;
                if available.is_empty() {
                    break;
                }
                if let Some(p) = available.iter().position(|&b| b == b'\n') {
                    self.reader.consume(p + 1);
                    break;
                }
                let len = available.len();
                self.reader.consume(len);
            }
            return Ok(Some(false));
        }
        Ok(Some(true))
    }

    /// The next record with its settled flag (what [`super::read_log`] needs).
    pub(super) fn next_item(&mut self) -> Option<Result<Item, CarmenError>> {
        while !self.done {
            let within_limit = match self.read_line() {
                Ok(Some(ok)) => ok,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(self.read_error(e)));
                }
            };
            self.lines += 1;
            if !within_limit {
                return Some(Err(
                    self.parse_error(format!("line longer than {MAX_LINE_BYTES} bytes"))
                ));
            }
            let text = match std::str::from_utf8(&self.buf) {
                Ok(text) => text,
                Err(e) => {
                    let message = format!(
                        "not text: invalid UTF-8 at byte {} of the line",
                        e.valid_up_to()
                    );
                    return Some(Err(self.parse_error(message)));
                }
            };
            match parse_line(text, self.lines, &mut self.params, self.no_return_override) {
                Ok(Line::Blank) => {}
                Ok(Line::Comment) => self.comments += 1,
                Ok(Line::Unknown(name)) => {
                    if let Some(count) = self.unknown.get_mut(name) {
                        *count += 1;
                    } else {
                        self.unknown.insert(name.to_string(), 1);
                    }
                }
                Ok(Line::Record(record, settled)) => return Some(Ok((record, settled))),
                Err(message) => return Some(Err(self.parse_error(message))),
            }
        }
        None
    }
}

impl<R: BufRead> Iterator for CarmenReader<R> {
    type Item = Result<Record, CarmenError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_item().map(|r| r.map(|(record, _)| record))
    }
}

impl<R: BufRead> FusedIterator for CarmenReader<R> {}

/// Opens a log file for streaming, decompressing gzip (`1f 8b`) or bzip2 (`BZh`)
/// as detected from the first bytes, whatever the file is called. Concatenated
/// (multi-stream) archives are read to the end.
///
/// # Errors
/// [`CarmenError::Io`] if the file cannot be opened or its first bytes read.
pub fn open(path: &Path) -> Result<CarmenReader<Box<dyn BufRead>>, CarmenError> {
    let name = path.display().to_string();
    let io_err = |source| CarmenError::Io {
        path: name.clone(),
        source,
    };
    let file = File::open(path).map_err(io_err)?;
    let mut raw = BufReader::with_capacity(BUFFER_BYTES, file);
    let magic = raw.fill_buf().map_err(io_err)?;
    let (reader, compressed): (Box<dyn BufRead>, bool) = if magic.starts_with(&[0x1f, 0x8b]) {
        let decoder = flate2::bufread::MultiGzDecoder::new(raw);
        (
            Box::new(BufReader::with_capacity(BUFFER_BYTES, decoder)),
            true,
        )
    } else if magic.starts_with(b"BZh") {
        let decoder = bzip2::bufread::MultiBzDecoder::new(raw);
        (
            Box::new(BufReader::with_capacity(BUFFER_BYTES, decoder)),
            true,
        )
    } else {
        (Box::new(raw), false)
    };
    let mut reader = CarmenReader::new(reader, name);
    reader.compressed = compressed;
    Ok(reader)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlong_line_is_one_error_and_reading_resumes() {
        let mut log = String::from("FLASER 1 1.0 0 0 0 0 0 0 1 h 1\n");
        log.push_str(&"x".repeat(MAX_LINE_BYTES + 10));
        log.push_str("\nFLASER 1 2.0 0 0 0 0 0 0 2 h 2\n");
        let items: Vec<_> = CarmenReader::new(log.as_bytes(), "long").collect();
        assert_eq!(items.len(), 3);
        assert!(matches!(items[0], Ok(Record::Laser(_))));
        match &items[1] {
            Err(e @ CarmenError::Parse { line: 2, .. }) => {
                assert!(e.to_string().starts_with("long:2: line longer than"), "{e}")
            }
            other => panic!("{other:?}"),
        }
        match &items[2] {
            Ok(Record::Laser(l)) => assert_eq!((l.line, l.scan.ranges[0]), (3, 2.0)),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn line_of_exactly_the_limit_is_accepted_as_text() {
        let mut log = String::from("#");
        log.push_str(&"x".repeat(MAX_LINE_BYTES - 1));
        log.push('\n');
        let mut r = CarmenReader::new(log.as_bytes(), "edge");
        assert!(r.next().is_none());
        assert_eq!(r.comments(), 1);
    }

    #[test]
    fn crlf_and_missing_final_newline() {
        let log = "ODOM 1 2 0 0 0 0 5 h 5\r\nODOM 1 2 0 0 0 0 6 h 6";
        let items: Vec<_> = CarmenReader::new(log.as_bytes(), "crlf").collect();
        assert_eq!(items.len(), 2);
        assert!(items.iter().all(|r| matches!(r, Ok(Record::Odometry(_)))));
    }

    #[test]
    fn invalid_utf8_is_a_parse_error() {
        let log: &[u8] = b"ODOM 1 2 0 0 0 0 5 h 5\nODOM \xff\xfe 2\nODOM 1 2 0 0 0 0 6 h 6\n";
        let items: Vec<_> = CarmenReader::new(log, "bin").collect();
        assert_eq!(items.len(), 3);
        match &items[1] {
            Err(e @ CarmenError::Parse { line: 2, .. }) => {
                assert!(e.to_string().contains("UTF-8"), "{e}")
            }
            other => panic!("{other:?}"),
        }
    }
}

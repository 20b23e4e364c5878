//! # emslam-fuzz
//!
//! Mutation fuzzing for parsers that read files: [`fuzz`] takes seed files (real
//! ones: excerpts of the logs, relations, maps, configurations and scenarios the
//! project reads), mutates them with the damage real files suffer (flipped,
//! inserted and deleted bytes, truncation, duplicated, dropped and reordered lines,
//! huge and non-finite numbers, tokens spliced from other seeds), writes each case
//! to a file and calls the parser on it. Every case must end, within
//! [`FuzzConfig::max_case`], in a value or in an error that names the file and the
//! place in it; a panic, a slow case or an error that does not say where are
//! failures, counted in the [`FuzzReport`] with the input saved for replay.
//!
//! A case that does not end at all (a hang) cannot be stopped from inside the
//! process: a watchdog thread saves its input, prints where it is, and aborts.
//!
//! Adding a parser is one call: give it a name, its seeds and a closure that
//! parses a path.
//!
//! # Example
//! ```
//! use emslam_fuzz::{FuzzConfig, Seed, fuzz};
//! let seeds = [Seed::new("numbers.txt", b"1 2 3\n4 5 6\n".to_vec())];
//! let report = fuzz("sum", &seeds, &FuzzConfig { cases: 200, ..FuzzConfig::default() }, |path| {
//!     let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
//!     let text = String::from_utf8_lossy(&bytes);
//!     let mut sum = 0.0f64;
//!     for (i, line) in text.lines().enumerate() {
//!         for t in line.split_whitespace() {
//!             sum += t.parse::<f64>()
//!                 .map_err(|e| format!("{}:{}: {t:?}: {e}", path.display(), i + 1))?;
//!         }
//!     }
//!     Ok::<f64, String>(sum)
//! });
//! assert_eq!(report.cases, 200);
//! assert!(report.is_clean(), "{report}");
//! ```

use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A seed file: its name (which the parser may rely on, e.g. `map.yaml`), its bytes,
/// and files written beside it once (e.g. the image a YAML names), left unmutated.
#[derive(Clone, Debug)]
pub struct Seed {
    /// File name of the mutated file.
    pub name: String,
    /// Its contents before mutation.
    pub bytes: Vec<u8>,
    /// Other files of the case, `(name, bytes)`, written unchanged.
    pub companions: Vec<(String, Vec<u8>)>,
}

impl Seed {
    /// A seed without companions.
    pub fn new(name: impl Into<String>, bytes: Vec<u8>) -> Self {
        Seed {
            name: name.into(),
            bytes,
            companions: Vec::new(),
        }
    }

    /// The seed with a companion file.
    pub fn with_companion(mut self, name: impl Into<String>, bytes: Vec<u8>) -> Self {
        self.companions.push((name.into(), bytes));
        self
    }
}

/// How long and how hard to fuzz.
#[derive(Clone, Debug)]
pub struct FuzzConfig {
    /// Cases to run.
    pub cases: usize,
    /// Seed of the mutations: the same seed gives the same cases.
    pub seed: u64,
    /// A case slower than this is a failure.
    pub max_case: Duration,
    /// A case still running after this is a hang: the process aborts.
    pub hang: Duration,
    /// Phrases that locate an error in a file without a line number (e.g.
    /// "truncated", "header"): whole-file errors whose place is what they name.
    pub whole_file_places: Vec<&'static str>,
    /// Where failing inputs are saved (default: the system's temporary folder).
    pub save_dir: Option<PathBuf>,
}

impl Default for FuzzConfig {
    fn default() -> Self {
        FuzzConfig {
            cases: 1000,
            seed: 1,
            max_case: Duration::from_secs(1),
            hang: Duration::from_secs(20),
            whole_file_places: Vec::new(),
            save_dir: None,
        }
    }
}

/// A failing case.
#[derive(Clone, Debug)]
pub struct Failure {
    /// Case number.
    pub case: usize,
    /// What went wrong.
    pub what: String,
    /// Where the input was saved.
    pub saved: Option<PathBuf>,
}

/// What a fuzzing run found.
#[derive(Clone, Debug, Default)]
pub struct FuzzReport {
    /// The parser's name.
    pub parser: String,
    /// Cases run.
    pub cases: usize,
    /// Cases the parser accepted.
    pub accepted: usize,
    /// Cases the parser refused with a well-placed error.
    pub refused: usize,
    /// Panics.
    pub panics: Vec<Failure>,
    /// Cases slower than [`FuzzConfig::max_case`].
    pub slow: Vec<Failure>,
    /// Errors that do not name the file and a place in it.
    pub unplaced: Vec<Failure>,
    /// The slowest case.
    pub slowest: Duration,
    /// Wall time of the whole run.
    pub wall: Duration,
}

impl FuzzReport {
    /// No panic, no slow case, every error placed.
    pub fn is_clean(&self) -> bool {
        self.panics.is_empty() && self.slow.is_empty() && self.unplaced.is_empty()
    }
}

impl fmt::Display for FuzzReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} cases ({} accepted, {} refused), {} panics, {} slow (> limit), {} errors without file and place; slowest case {:.1} ms; {:.1} s",
            self.parser,
            self.cases,
            self.accepted,
            self.refused,
            self.panics.len(),
            self.slow.len(),
            self.unplaced.len(),
            self.slowest.as_secs_f64() * 1e3,
            self.wall.as_secs_f64()
        )?;
        for (kind, list) in [
            ("panic", &self.panics),
            ("slow", &self.slow),
            ("unplaced", &self.unplaced),
        ] {
            for failure in list.iter().take(5) {
                write!(
                    f,
                    "\n  {kind} at case {}: {} (input: {})",
                    failure.case,
                    failure.what,
                    failure
                        .saved
                        .as_ref()
                        .map_or_else(|| "not saved".into(), |p| p.display().to_string())
                )?;
            }
        }
        Ok(())
    }
}

/// Numbers that break parsers: huge, tiny, non-finite, overflowing integers.
const NASTY_NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e308",
    "-1e308",
    "1e309",
    "1e-320",
    "1e-400",
    "0",
    "-0",
    "-1",
    "4294967296",
    "18446744073709551616",
    "-9223372036854775809",
    "99999999999999999999999999",
    "1.0.0",
    "0x10",
    "+",
    "-",
    ".",
    "",
];

/// One mutation of `bytes`, drawn from `rng`; `splice` is material from the other
/// seeds.
fn mutate_once(bytes: &mut Vec<u8>, splice: &[u8], rng: &mut impl Rng) {
    let len = bytes.len();
    let at = |rng: &mut dyn rand::Rng, n: usize| if n == 0 { 0 } else { rng.random_range(0..n) };
    match rng.random_range(0..11u8) {
        0 if len > 0 => {
            let i = at(rng, len);
            bytes[i] ^= 1 << rng.random_range(0..8);
        }
        1 if len > 0 => {
            let i = at(rng, len);
            bytes[i] = rng.random();
        }
        2 => {
            let i = at(rng, len + 1);
            let n = rng.random_range(1..=8);
            let new: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            bytes.splice(i..i, new);
        }
        3 if len > 0 => {
            let i = at(rng, len);
            let n = rng.random_range(1..=16).min(len - i);
            bytes.drain(i..i + n);
        }
        4 => bytes.truncate(at(rng, len + 1)),
        5..=7 => {
            // Line operations: duplicate, drop or swap lines.
            let mut lines: Vec<Vec<u8>> =
                bytes.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
            let n = lines.len();
            if n == 0 {
                return;
            }
            let (i, j) = (at(rng, n), at(rng, n));
            match rng.random_range(0..3u8) {
                0 => {
                    let l = lines[i].clone();
                    lines.insert(j, l);
                }
                1 => {
                    lines.remove(i);
                }
                _ => lines.swap(i, j),
            }
            *bytes = lines.join(&b'\n');
        }
        8 | 9 => {
            // Replace a token that looks like a number with a nasty one.
            let starts: Vec<usize> = (0..len)
                .filter(|&i| {
                    (bytes[i].is_ascii_digit() || bytes[i] == b'-')
                        && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric() && bytes[i - 1] != b'.')
                })
                .collect();
            if starts.is_empty() {
                return;
            }
            let s = starts[at(rng, starts.len())];
            let e = (s..len)
                .find(|&i| {
                    !(bytes[i].is_ascii_alphanumeric() || matches!(bytes[i], b'.' | b'-' | b'+'))
                })
                .unwrap_or(len);
            let nasty = NASTY_NUMBERS[at(rng, NASTY_NUMBERS.len())].as_bytes();
            bytes.splice(s..e, nasty.iter().copied());
        }
        _ if !splice.is_empty() => {
            // Splice a line of another seed in.
            let lines: Vec<&[u8]> = splice.split(|&b| b == b'\n').collect();
            let l = lines[at(rng, lines.len())];
            let i = at(rng, len + 1);
            let mut piece = l.to_vec();
            piece.push(b'\n');
            bytes.splice(i..i, piece);
        }
        _ => {}
    }
}

/// Whether `message` names one of `files` and a place in it (see the module docs).
fn is_placed(message: &str, files: &[String], whole_file: &[&str]) -> bool {
    let named: Vec<usize> = files
        .iter()
        .filter_map(|f| message.find(f.as_str()).map(|i| i + f.len()))
        .collect();
    if named.is_empty() {
        return false;
    }
    let after_name_is_line = named.iter().any(|&i| {
        let rest = &message[i..];
        rest.strip_prefix(':')
            .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))
    });
    let lower = message.to_lowercase();
    let mentions_line = ["line ", "byte ", "offset ", "column "].iter().any(|w| {
        lower
            .match_indices(w)
            .any(|(i, _)| lower[i + w.len()..].starts_with(|c: char| c.is_ascii_digit()))
    });
    after_name_is_line
        || mentions_line
        || whole_file.iter().any(|p| lower.contains(&p.to_lowercase()))
}

/// Runs `config.cases` mutated cases of `seeds` through `parse`, which is given the
/// path of the case's file; see the [crate docs](crate).
///
/// # Panics
/// If `seeds` is empty or the temporary folder cannot be written.
pub fn fuzz<T, E: fmt::Display>(
    parser: &str,
    seeds: &[Seed],
    config: &FuzzConfig,
    parse: impl Fn(&Path) -> Result<T, E>,
) -> FuzzReport {
    assert!(!seeds.is_empty(), "{parser}: no seeds");
    // Cases live in memory where the system has a tmpfs: rewriting a file on a disk
    // file system (ext4's flush on truncate-and-rewrite) costs milliseconds a case.
    let shm = Path::new("/dev/shm");
    let dir = if shm.is_dir() {
        tempfile::tempdir_in(shm)
    } else {
        tempfile::tempdir()
    }
    .expect("a temporary folder");
    let save_dir = config
        .save_dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("emslam-fuzz-failures"));
    let splice: Vec<u8> = seeds.iter().flat_map(|s| s.bytes.clone()).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
    let mut report = FuzzReport {
        parser: parser.to_string(),
        ..FuzzReport::default()
    };

    // The watchdog: aborts with the case's input if one runs past `hang`.
    let started_ms = Arc::new(AtomicU64::new(u64::MAX));
    let current: Arc<Mutex<(usize, Vec<u8>)>> = Arc::new(Mutex::new((0, Vec::new())));
    let done = Arc::new(AtomicBool::new(false));
    let epoch = Instant::now();
    let watchdog = {
        let (started_ms, current, done) = (started_ms.clone(), current.clone(), done.clone());
        let (hang, parser, save_dir) = (config.hang, parser.to_string(), save_dir.clone());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
                let s = started_ms.load(Ordering::Relaxed);
                let now = epoch.elapsed().as_millis() as u64;
                if s != u64::MAX && now.saturating_sub(s) > hang.as_millis() as u64 {
                    let (case, input) = current.lock().map(|g| g.clone()).unwrap_or_default();
                    let path = save_dir.join(format!("{parser}-hang-{case}.bin"));
                    let _ = std::fs::create_dir_all(&save_dir);
                    let _ = std::fs::write(&path, &input);
                    eprintln!(
                        "{parser}: case {case} has run for over {:?}: a hang; input saved to {}",
                        hang,
                        path.display()
                    );
                    std::process::abort();
                }
            }
        })
    };

    let run_started = Instant::now();
    let previous_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for case in 0..config.cases {
        let seed_index = rng.random_range(0..seeds.len());
        let seed = &seeds[seed_index];
        let mut bytes = seed.bytes.clone();
        for _ in 0..rng.random_range(1..=4) {
            mutate_once(&mut bytes, &splice, &mut rng);
        }
        // One folder per seed, its companions written once: a case rewrites only the
        // mutated file, and the parser never writes.
        let case_dir = dir.path().join(format!("s{seed_index}"));
        let mut files: Vec<String> = seed
            .companions
            .iter()
            .map(|(name, _)| case_dir.join(name).display().to_string())
            .collect();
        if !case_dir.exists() {
            std::fs::create_dir_all(&case_dir).expect("a case folder");
            for (name, content) in &seed.companions {
                std::fs::write(case_dir.join(name), content).expect("a companion file");
            }
        }
        let path = case_dir.join(&seed.name);
        std::fs::write(&path, &bytes).expect("a case file");
        files.push(path.display().to_string());
        if let Ok(mut g) = current.lock() {
            *g = (case, bytes.clone());
        }
        started_ms.store(epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
        let t = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| parse(&path)));
        let elapsed = t.elapsed();
        started_ms.store(u64::MAX, Ordering::Relaxed);
        report.cases += 1;
        report.slowest = report.slowest.max(elapsed);
        let save = |kind: &str| {
            let p = save_dir.join(format!("{parser}-{kind}-{case}-{}", seed.name));
            std::fs::create_dir_all(&save_dir).ok()?;
            std::fs::write(&p, &bytes).ok()?;
            Some(p)
        };
        match outcome {
            Err(payload) => {
                let what = payload
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "a panic".into());
                report.panics.push(Failure {
                    case,
                    what,
                    saved: save("panic"),
                });
                continue;
            }
            Ok(Ok(_)) => report.accepted += 1,
            Ok(Err(e)) => {
                let message = e.to_string();
                if is_placed(&message, &files, &config.whole_file_places) {
                    report.refused += 1;
                } else {
                    report.unplaced.push(Failure {
                        case,
                        what: message,
                        saved: save("unplaced"),
                    });
                }
            }
        }
        if elapsed > config.max_case {
            report.slow.push(Failure {
                case,
                what: format!("{:.2} s", elapsed.as_secs_f64()),
                saved: save("slow"),
            });
        }
    }
    std::panic::set_hook(previous_hook);
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    report.wall = run_started.elapsed();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_recognised() {
        let files = ["/t/a.clf".to_string()];
        assert!(is_placed("/t/a.clf:12: bad number", &files, &[]));
        assert!(is_placed(
            "TOML parse error at line 3, column 1 in /t/a.clf",
            &files,
            &[]
        ));
        assert!(!is_placed("/t/a.clf: bad", &files, &[]));
        assert!(is_placed("/t/a.clf: truncated PGM", &files, &["truncated"]));
        assert!(!is_placed("a.clf:3: bad", &["/t/b.clf".to_string()], &[]));
    }

    #[test]
    fn panics_and_unplaced_errors_are_counted() {
        let seeds = [Seed::new("x.txt", b"1 2 3\n".to_vec())];
        let config = FuzzConfig {
            cases: 50,
            ..FuzzConfig::default()
        };
        let r = fuzz("panicky", &seeds, &config, |_| -> Result<(), String> {
            panic!("boom")
        });
        assert_eq!(r.panics.len(), 50);
        let r = fuzz("vague", &seeds, &config, |_| -> Result<(), String> {
            Err("bad".into())
        });
        assert_eq!(r.unplaced.len(), 50);
        assert!(!r.is_clean());
    }

    #[test]
    fn mutations_are_reproducible_and_vary() {
        let run = |seed| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            (0..20)
                .map(|_| {
                    let mut b = b"FLASER 3 1.0 2.0 3.0 0 0 0\nODOM 1 2 3\n".to_vec();
                    mutate_once(&mut b, b"PARAM x 1\n", &mut rng);
                    b
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        let cases = run(3);
        assert!(cases.iter().collect::<std::collections::HashSet<_>>().len() > 10);
    }
}

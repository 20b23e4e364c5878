//! gzip and bzip2 logs: detected by magic bytes whatever the name, concatenated
//! streams read to the end, truncated archives reported with file and line.

use std::io::Write;
use std::path::Path;

use emslam_io::carmen::{CarmenError, ReadOptions, read_log};

/// A valid log of `n` five-beam lasers (and as many ODOM lines), about 200 bytes a line.
fn plain_log(n: usize) -> String {
    let mut s = String::from("# test log\n");
    for i in 0..n {
        let t = 1000.0 + i as f64 * 0.2;
        let x = i as f64 * 0.01;
        s.push_str(&format!(
            "ODOM {x:.6} 0.000000 0.000000 0 0 0 {:.6} host {t:.6}\n",
            t - 0.05
        ));
        s.push_str(&format!(
            "FLASER 5 1.{i:03} 2.5 3.5 4.5 5.5 {x:.6} 0.000000 0.000000 {x:.6} 0.000000 0.000000 {t:.6} host {t:.6}\n"
        ));
    }
    s
}

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}

fn bzip(data: &[u8]) -> Vec<u8> {
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn compressed_logs_read_like_plain_ones_whatever_their_name() {
    let dir = tempfile::tempdir().unwrap();
    let text = plain_log(300);
    let plain = read_log(
        &write(dir.path(), "a.clf", text.as_bytes()),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(plain.lasers.len(), 300);
    // Misleading names on purpose: the content decides.
    for (name, bytes) in [
        ("gz_named.clf", gzip(text.as_bytes())),
        ("bz_named.gz", bzip(text.as_bytes())),
        ("b.clf.bz2", bzip(text.as_bytes())),
    ] {
        let log = read_log(&write(dir.path(), name, &bytes), &ReadOptions::default()).unwrap();
        assert_eq!(log, plain, "{name}");
    }
}

#[test]
fn concatenated_streams_are_read_to_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let text = plain_log(100);
    // Split at a line boundary so that each member holds whole lines.
    let cut = text[..text.len() / 2].rfind('\n').unwrap() + 1;
    let (first, second) = text.split_at(cut);
    for (name, a, b) in [
        ("multi.gz", gzip(first.as_bytes()), gzip(second.as_bytes())),
        ("multi.bz2", bzip(first.as_bytes()), bzip(second.as_bytes())),
    ] {
        let mut bytes = a;
        bytes.extend_from_slice(&b);
        let log = read_log(&write(dir.path(), name, &bytes), &ReadOptions::default()).unwrap();
        assert_eq!(log.lasers.len(), 100, "{name}");
        assert_eq!(log.odometry_messages, 100, "{name}");
    }
}

#[test]
fn truncated_archives_are_decompress_errors_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = plain_log(400);
    for (name, bytes) in [
        ("cut.clf.gz", gzip(text.as_bytes())),
        ("cut.clf.bz2", bzip(text.as_bytes())),
    ] {
        for keep in [bytes.len() / 2, bytes.len() - 3, 12] {
            let path = write(dir.path(), name, &bytes[..keep]);
            for options in [
                ReadOptions::default(),
                ReadOptions {
                    skip_bad_lines: true,
                    ..Default::default()
                },
            ] {
                match read_log(&path, &options) {
                    Err(e @ CarmenError::Decompress { .. }) => {
                        let CarmenError::Decompress { line, .. } = &e else {
                            unreachable!()
                        };
                        let msg = e.to_string();
                        assert!(
                            msg.starts_with(&format!("{}:{line}: ", path.display())),
                            "{msg}"
                        );
                        assert!(
                            msg.contains("truncated or corrupt compressed file"),
                            "{msg}"
                        );
                        assert!(*line >= 1 && *line <= 802, "{msg}");
                    }
                    other => panic!("{name} cut to {keep} bytes: {other:?}"),
                }
            }
        }
    }
}

#[test]
fn corrupt_archive_body_is_a_decompress_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = plain_log(200);
    for (name, mut bytes) in [
        ("bad.gz", gzip(text.as_bytes())),
        ("bad.bz2", bzip(text.as_bytes())),
    ] {
        let mid = bytes.len() / 2;
        for b in &mut bytes[mid..mid + 16] {
            *b ^= 0x5a;
        }
        let path = write(dir.path(), name, &bytes);
        // Skipping bad lines, so that garbage decoded from a corrupt deflate block
        // (deflate has no block checksum) cannot hide the end-of-stream CRC failure.
        match read_log(
            &path,
            &ReadOptions {
                skip_bad_lines: true,
                ..Default::default()
            },
        ) {
            Err(CarmenError::Decompress { path: p, .. }) => {
                assert_eq!(p, path.display().to_string())
            }
            other => panic!("{name}: {other:?}"),
        }
    }
}

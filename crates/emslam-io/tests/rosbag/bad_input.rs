//! Damaged bags: truncated MCAP, corrupt and empty SQLite, files that are no bag,
//! and a message that is not the type its topic says. Each is an error naming the
//! file (and the topic, message and stamp where there is one), never a panic; with
//! `skip_bad_messages` the readable part is used and the damage reported.

use std::path::{Path, PathBuf};

use emslam_io::rosbag::{BagOptions, read_bag};

use crate::common::fixture_bag;

fn copy_to(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn mcap_bytes() -> Vec<u8> {
    std::fs::read(fixture_bag("room_mcap").join("room_mcap.mcap")).unwrap()
}

fn db3_bytes() -> Vec<u8> {
    std::fs::read(fixture_bag("room_db3").join("room_db3.db3")).unwrap()
}

#[test]
fn truncated_mcap_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = mcap_bytes();
    for cut in [
        0,
        7,
        8,
        100,
        bytes.len() / 3,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let p = copy_to(dir.path(), "cut.mcap", &bytes[..cut]);
        let e = read_bag(&p, &BagOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("cut.mcap"), "cut at {cut}: {e}");
        assert!(
            e.contains("truncated") || e.contains("neither MCAP nor SQLite"),
            "cut at {cut}: {e}"
        );
    }
}

#[test]
fn a_truncated_single_chunk_has_nothing_to_read() {
    // rosbags writes 1 MiB chunks: this small bag is one chunk, so a cut anywhere in
    // it leaves no complete message; the error says the file is damaged.
    let dir = tempfile::tempdir().unwrap();
    let bytes = mcap_bytes();
    let p = copy_to(dir.path(), "cut.mcap", &bytes[..bytes.len() / 2]);
    let options = BagOptions {
        skip_bad_messages: true,
        ..BagOptions::default()
    };
    let e = read_bag(&p, &options).unwrap_err().to_string();
    assert!(e.contains("damaged") && e.contains("truncated"), "{e}");
}

#[test]
fn corrupt_and_empty_sqlite_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = db3_bytes();
    // Pages past the header overwritten: SQLite reports a malformed database.
    let mut smashed = good.clone();
    for b in &mut smashed[4096..] {
        *b = 0xa5;
    }
    let p = copy_to(dir.path(), "smashed.db3", &smashed);
    let e = read_bag(&p, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("smashed.db3") && e.contains("SQLite"), "{e}");
    // A database header with garbage after its magic.
    let mut header = good.clone();
    for b in &mut header[16..100] {
        *b = 0xff;
    }
    let p = copy_to(dir.path(), "header.db3", &header);
    let e = read_bag(&p, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("header.db3"), "{e}");
    // An empty file and random bytes are no storage file at all.
    for (name, bytes) in [
        ("empty.db3", &b""[..]),
        ("noise.mcap", &b"\x00\x01not a bag at all"[..]),
    ] {
        let p = copy_to(dir.path(), name, bytes);
        let e = read_bag(&p, &BagOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(name) && e.contains("neither MCAP nor SQLite"),
            "{e}"
        );
    }
}

#[test]
fn a_message_of_another_type_names_topic_index_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = copy_to(dir.path(), "edited.db3", &db3_bytes());
    {
        let db = rusqlite::Connection::open(&p).unwrap();
        // The 3rd scan becomes a std_msgs/String ("hi") while its topic says LaserScan.
        db.execute(
            "UPDATE messages SET data = X'000100000300000068690000' WHERE id = (
                 SELECT m.id FROM messages m JOIN topics t ON m.topic_id = t.id
                 WHERE t.name = '/scan' ORDER BY m.timestamp LIMIT 1 OFFSET 2)",
            [],
        )
        .unwrap();
    }
    let e = read_bag(&p, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("edited.db3: /scan message 3"), "{e}");
    assert!(e.contains("not a valid LaserScan"), "{e}");
    let options = BagOptions {
        skip_bad_messages: true,
        ..BagOptions::default()
    };
    let bag = read_bag(&p, &options).unwrap();
    assert_eq!(bag.info.bad_messages, 1);
    assert_eq!(bag.log.lasers.len(), 40);
    assert_eq!(bag.log.stats.skipped_bad, 1);
}

#[test]
fn bad_metadata_and_missing_storage_files() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  relative_file_paths: [bag_0.mcap]\n",
    )
    .unwrap();
    let e = read_bag(&bag, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("metadata.yaml") && e.contains("bag_0.mcap"),
        "{e}"
    );
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information: [unclosed",
    )
    .unwrap();
    let e = read_bag(&bag, &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("metadata.yaml") && e.contains("not YAML"), "{e}");
    let e = read_bag(&dir.path().join("nothing.mcap"), &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nothing.mcap"), "{e}");
}

#[test]
fn empty_option_values_are_refused() {
    let e = read_bag(
        &fixture_bag("room_mcap"),
        &BagOptions {
            base_frame: " ".into(),
            ..BagOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("base frame is empty"), "{e}");
}

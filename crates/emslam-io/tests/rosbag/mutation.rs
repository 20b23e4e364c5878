//! Mutations of real bags (bytes flipped, inserted, deleted, the file cut): the
//! reader returns a result or an error naming the file, and never panics. Storage
//! files of both formats: the committed synthetic bags, and a bag of the first 300
//! scans of fr-clinic written at test time by `rosbags` (skipped without Python).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use emslam_io::rosbag::{BagOptions, read_bag};

use crate::common::fixture_bag;
use crate::{bags_or_skip, data_or_skip};

/// A small, seeded generator (xorshift64*), so failures replay.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One random mutation of `bytes`, and its name for the failure message.
fn mutate(bytes: &[u8], rng: &mut Rng) -> (Vec<u8>, String) {
    let mut b = bytes.to_vec();
    let at = rng.below(b.len());
    let what = match rng.below(5) {
        0 => {
            let bit = 1u8 << rng.below(8);
            b[at] ^= bit;
            format!("flip bit {bit:#x} at {at}")
        }
        1 => {
            let n = 1 + rng.below(16);
            for i in 0..n {
                if let Some(x) = b.get_mut(at + i) {
                    *x = rng.next() as u8;
                }
            }
            format!("overwrite {n} bytes at {at}")
        }
        2 => {
            let n = 1 + rng.below(64);
            let insert: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            b.splice(at..at, insert);
            format!("insert {n} bytes at {at}")
        }
        3 => {
            let n = (1 + rng.below(256)).min(b.len() - at);
            b.drain(at..at + n);
            format!("delete {n} bytes at {at}")
        }
        _ => {
            b.truncate(at);
            format!("truncate to {at}")
        }
    };
    (b, what)
}

/// Reads `rounds` mutations of the storage file `original`; returns how many
/// were read without error (the rest were errors; a panic fails the test).
fn survive(original: &Path, rounds: usize, seed: u64) -> usize {
    let bytes = std::fs::read(original).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join(original.file_name().unwrap());
    let mut rng = Rng(seed);
    let mut ok = 0;
    for round in 0..rounds {
        let (mutated, what) = mutate(&bytes, &mut rng);
        std::fs::write(&target, &mutated).unwrap();
        for skip in [false, true] {
            let options = BagOptions {
                skip_bad_messages: skip,
                ..BagOptions::default()
            };
            let result = catch_unwind(AssertUnwindSafe(|| read_bag(&target, &options)));
            match result {
                Err(_) => panic!(
                    "{} round {round} ({what}, skip {skip}) panicked",
                    original.display()
                ),
                Ok(Ok(_)) => ok += 1,
                Ok(Err(e)) => {
                    let text = e.to_string();
                    assert!(
                        text.contains(&*target.to_string_lossy()),
                        "round {round} ({what}): error does not name the file: {text}"
                    );
                }
            }
        }
    }
    ok
}

#[test]
fn mutated_synthetic_bags_never_panic() {
    for (bag, file) in [
        ("room_mcap", "room_mcap.mcap"),
        ("room_db3", "room_db3.db3"),
    ] {
        let ok = survive(&fixture_bag(bag).join(file), 300, 0x5eed_0001);
        println!("{file}: {ok} of 600 mutated reads succeeded, the rest were errors");
    }
}

#[test]
fn mutated_real_bags_never_panic() {
    let log = data_or_skip!("fr-clinic/fr-clinic_robotlaser.clf.bz2");
    let bags = bags_or_skip!(&log, Some(300));
    for (bag, file) in [("mcap", "mcap.mcap"), ("db3", "db3.db3")] {
        let ok = survive(&bags.path().join(bag).join(file), 150, 0x5eed_0002);
        println!("fr-clinic {file}: {ok} of 300 mutated reads succeeded, the rest were errors");
    }
}

//! No input makes the reader panic: random bytes, and random mutations of real
//! lines (the mutations reach deep into the parser, where random bytes do not).

use emslam_io::carmen::{CarmenReader, Record};
use proptest::prelude::*;

const REAL_LINES: &[&str] = &[
    "FLASER 5 1.07 1.07 81.83 1.08 1.08 0.000000 0.000000 -0.002458 0.000000 0.000000 -0.002458 976052857.337530 nohost 0.000246",
    "ODOM 0.000000 0.000000 -0.002458 0.000000 0.000000 0.000000 976052857.337284 nohost 0.000000",
    "ROBOTLASER1 0 -1.566433 3.141593 0.017453 81.900000 0.010000 0 3 15.960 15.910 81.91 0 0.425314 -0.000674 -0.003076 0.205315 0.000002 -0.003076 0.000000 0.000000 0.000000 0.000000 0.000000 1232658641.501290 zoidberg2 163.284797",
    "TRUEPOS 1.0 2.0 0.5 0.9 2.1 0.4 100.0 sim 100.0",
    "PARAM laser_front_laser_resolution 0.5 nohost 0",
    "PARAM robot_front_laser_max_range 8.0 nohost 0",
    "PARAM robot_frontlaser_offset 0.2 nohost 0",
    "RLASER 2 1.0 2.0 0 0 3.14 0 0 0 1.0 h 1.0",
    "# comment",
];

const NASTY_TOKENS: &[&str] = &[
    "",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e309",
    "-1",
    "-0",
    "0",
    "18446744073709551616",
    "10001",
    "4294967296",
    "1.0.0",
    "+",
    "-",
    ".",
    "\u{0}",
    "\u{7f}",
    "é",
    "FLASER",
    "ODOM",
    "#",
    "0x10",
    "1e-400",
    "999999999999999999999999",
];

fn drain(bytes: &[u8]) {
    for item in CarmenReader::new(bytes, "fuzz") {
        match item {
            Ok(Record::Laser(l) | Record::RearLaser(l)) => {
                assert!(!l.scan.ranges.is_empty() && l.scan.ranges.len() <= 10_000);
                assert!(l.scan.ranges.iter().all(|r| r.is_finite() && *r >= 0.0));
                assert!(l.timestamp.is_finite() && l.odom_from_robot.is_finite());
                assert!(l.robot_from_laser.is_finite());
            }
            Ok(Record::Odometry(o)) => {
                assert!(o.timestamp.is_finite() && o.odom_from_robot.is_finite())
            }
            Ok(_) => {}
            Err(e) => {
                let text = e.to_string();
                assert!(text.starts_with("fuzz:"), "{text}");
            }
        }
    }
}

#[derive(Clone, Debug)]
enum Mutation {
    Replace(usize, usize),
    Delete(usize),
    Duplicate(usize),
    Truncate(usize),
    FlipByte(usize, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 0..NASTY_TOKENS.len()).prop_map(|(i, t)| Mutation::Replace(i, t)),
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Duplicate),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::FlipByte(i, b)),
    ]
}

fn mutate(line: &str, mutations: &[Mutation]) -> Vec<u8> {
    let mut tokens: Vec<String> = line.split(' ').map(str::to_string).collect();
    let mut tail_ops = Vec::new();
    for m in mutations {
        let n = tokens.len().max(1);
        match *m {
            Mutation::Replace(i, t) if !tokens.is_empty() => {
                tokens[i % n] = NASTY_TOKENS[t].to_string()
            }
            Mutation::Delete(i) if !tokens.is_empty() => {
                tokens.remove(i % n);
            }
            Mutation::Duplicate(i) if !tokens.is_empty() => {
                let t = tokens[i % n].clone();
                tokens.insert(i % n, t);
            }
            _ => tail_ops.push(m.clone()),
        }
    }
    let mut bytes = tokens.join(" ").into_bytes();
    for m in tail_ops {
        let n = bytes.len().max(1);
        match m {
            Mutation::Truncate(i) => bytes.truncate(i % n),
            Mutation::FlipByte(i, b) if !bytes.is_empty() => bytes[i % n] = b,
            _ => {}
        }
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        drain(&bytes);
    }

    #[test]
    fn random_text_never_panics(text in "[A-Z0-9 .eE+\\-#\n\r\t]{0,300}") {
        drain(text.as_bytes());
    }

    #[test]
    fn mutated_real_lines_never_panic(
        picks in proptest::collection::vec((0..REAL_LINES.len(), proptest::collection::vec(mutation(), 0..4)), 1..8)
    ) {
        let mut log = Vec::new();
        for (line, mutations) in &picks {
            log.extend_from_slice(&mutate(REAL_LINES[*line], mutations));
            log.push(b'\n');
        }
        drain(&log);
    }
}

//! Turning one line of text into a [`Record`]: tokenising, checking field counts
//! and values, and laying out the beams. No I/O happens here; the only state is the
//! laser parameters learnt from earlier `PARAM` lines.
//!
//! Tokens are visited once with `split_ascii_whitespace` and parsed in place, so a
//! laser line costs one allocation (its range vector) and no per-token work beyond
//! the number parse.

use std::f64::consts::PI;
use std::str::SplitAsciiWhitespace;

use emslam_core::{LaserScan, Pose2};

use super::{LaserReading, OdometryReading, Record, TruePose};

/// The most beams (and remission values) a laser message may carry; anything above
/// is a corrupt count, not a sensor.
pub(super) const MAX_BEAMS: usize = 10_000;

/// What a line turned out to be.
#[derive(Debug)]
pub(super) enum Line<'a> {
    /// Blank, ignored.
    Blank,
    /// A `#` comment.
    Comment,
    /// A well-formed message name this reader does not interpret.
    Unknown(&'a str),
    /// A parsed record; for lasers, whether `no_return_range` was settled by the
    /// message, a `PARAM` or the caller (`true`), or is still to be found from the
    /// whole log (`false`, FLASER/RLASER only).
    Record(Record, bool),
}

/// Layout hints for one laser, from `PARAM` lines seen so far.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LaserParams {
    /// Laser position along the robot's x axis, metres.
    offset_x: Option<f64>,
    /// Angle between beams, radians.
    resolution: Option<f64>,
    /// Field of view, radians.
    fov: Option<f64>,
    /// Readings at or beyond this are no return, metres (at f32 precision).
    max_range: Option<f64>,
}

/// The laser parameters of the front and rear lasers.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ParamState {
    front: LaserParams,
    rear: LaserParams,
}

#[derive(Clone, Copy)]
enum ParamKind {
    Offset,
    Resolution,
    Fov,
    MaxRange,
}

/// Which laser parameter a `PARAM` name sets, if any (see the module docs of
/// [`super`] for the names recognised).
fn param_kind(name: &str) -> Option<(bool, ParamKind)> {
    let lower = name.to_ascii_lowercase();
    let rear = lower.contains("rear");
    let laser = lower.contains("laser");
    let kind = if lower.contains("laser_offset") || lower.contains("laseroffset") {
        ParamKind::Offset
    } else if lower.contains("max_range")
        || lower.contains("maxrange")
        || (laser && lower.ends_with("_max"))
    {
        ParamKind::MaxRange
    } else if laser && lower.ends_with("resolution") {
        ParamKind::Resolution
    } else if laser && lower.ends_with("_fov") {
        ParamKind::Fov
    } else {
        return None;
    };
    Some((rear, kind))
}

impl ParamState {
    /// Records a `PARAM` if it is one of the laser parameters this reader uses.
    fn apply(&mut self, name: &str, value: &str) -> Result<(), String> {
        let Some((rear, kind)) = param_kind(name) else {
            return Ok(());
        };
        let v = parse_finite_f64(value).ok_or_else(|| {
            format!(
                "PARAM {name}: expected a finite number, found {}",
                show(value)
            )
        })?;
        let laser = if rear {
            &mut self.rear
        } else {
            &mut self.front
        };
        let positive = |v: f64| {
            if v > 0.0 {
                Ok(v)
            } else {
                Err(format!("PARAM {name}: must be positive, found {v}"))
            }
        };
        match kind {
            ParamKind::Offset => laser.offset_x = Some(v),
            ParamKind::Resolution => laser.resolution = Some(positive(v)?.to_radians()),
            ParamKind::Fov => laser.fov = Some(positive(v)?.to_radians()),
            ParamKind::MaxRange => laser.max_range = Some(snap_to_f32(positive(v)?)),
        }
        Ok(())
    }
}

/// Rounds a range threshold to f32 precision, so that a reading written as the same
/// decimal (ranges are stored as f32) compares equal to it, not just below.
pub(super) fn snap_to_f32(v: f64) -> f64 {
    if v.is_finite() { v as f32 as f64 } else { v }
}

/// A token for an error message: quoted, and cut short if it is long.
fn show(token: &str) -> String {
    const MAX: usize = 40;
    if token.len() <= MAX {
        format!("{token:?}")
    } else {
        let mut end = MAX;
        while !token.is_char_boundary(end) {
            end -= 1;
        }
        format!("{:?}…", &token[..end])
    }
}

fn parse_finite_f64(token: &str) -> Option<f64> {
    token.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// The tokens of one line, with the position of the last one handed out (1-based,
/// the message name being token 1) for error messages.
struct Tokens<'a> {
    it: SplitAsciiWhitespace<'a>,
    index: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, field: &str) -> Result<&'a str, String> {
        self.index += 1;
        self.it
            .next()
            .ok_or_else(|| format!("missing field {field} (token {})", self.index))
    }

    fn f64(&mut self, field: &str) -> Result<f64, String> {
        let t = self.next(field)?;
        parse_finite_f64(t).ok_or_else(|| {
            format!(
                "{field} (token {}): expected a finite number, found {}",
                self.index,
                show(t)
            )
        })
    }

    fn int(&mut self, field: &str) -> Result<i64, String> {
        let t = self.next(field)?;
        t.parse::<i64>().map_err(|_| {
            format!(
                "{field} (token {}): expected an integer, found {}",
                self.index,
                show(t)
            )
        })
    }

    /// A beam (or remission) count in `min..=MAX_BEAMS`.
    fn count(&mut self, field: &str, min: usize) -> Result<usize, String> {
        let t = self.next(field)?;
        match t.parse::<usize>() {
            Ok(n) if (min..=MAX_BEAMS).contains(&n) => Ok(n),
            Ok(n) => Err(format!(
                "{field} (token {}): {n} is outside {min}..={MAX_BEAMS}",
                self.index
            )),
            Err(_) => Err(format!(
                "{field} (token {}): expected a count, found {}",
                self.index,
                show(t)
            )),
        }
    }

    fn ranges(&mut self, n: usize) -> Result<Vec<f32>, String> {
        let mut ranges = Vec::with_capacity(n);
        for beam in 0..n {
            self.index += 1;
            let t = self
                .it
                .next()
                .ok_or_else(|| format!("missing range of beam {beam}"))?;
            match t.parse::<f32>() {
                Ok(r) if r.is_finite() && r >= 0.0 => ranges.push(r),
                Ok(r) if r.is_finite() => {
                    return Err(format!(
                        "range of beam {beam} (token {}) is negative: {r}",
                        self.index
                    ));
                }
                _ => {
                    return Err(format!(
                        "range of beam {beam} (token {}): expected a finite number, found {}",
                        self.index,
                        show(t)
                    ));
                }
            }
        }
        Ok(ranges)
    }

    fn pose(&mut self, fields: [&str; 3]) -> Result<Pose2, String> {
        Ok(Pose2::new(
            self.f64(fields[0])?,
            self.f64(fields[1])?,
            self.f64(fields[2])?,
        ))
    }

    /// The `ipc_timestamp host logger_timestamp` tail; returns the ipc timestamp.
    fn tail(&mut self) -> Result<f64, String> {
        let ipc = self.f64("ipc_timestamp")?;
        self.next("ipc_hostname")?;
        self.f64("logger_timestamp")?;
        Ok(ipc)
    }
}

fn token_count_error(message: &str, layout: &str, expected: usize, found: usize) -> String {
    format!("{message}: expected {expected} tokens ({layout}), found {found}")
}

/// True when `name` can be a CARMEN message name (letters, digits, `_`, `-`); other
/// first tokens mean the line is not a CARMEN message at all.
fn is_message_name(name: &str) -> bool {
    name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// Parses one line (without its line ending).
pub(super) fn parse_line<'a>(
    text: &'a str,
    line: usize,
    params: &mut ParamState,
    no_return_override: Option<f64>,
) -> Result<Line<'a>, String> {
    let trimmed = text.trim_start_matches(|c: char| c.is_ascii_whitespace());
    if trimmed.is_empty() {
        return Ok(Line::Blank);
    }
    if trimmed.starts_with('#') {
        return Ok(Line::Comment);
    }
    let total = trimmed.split_ascii_whitespace().count();
    let mut t = Tokens {
        it: trimmed.split_ascii_whitespace(),
        index: 0,
    };
    let name = t.next("message name")?;
    let record = match name {
        "FLASER" | "RLASER" => {
            let rear = name == "RLASER";
            let laser = if rear { &params.rear } else { &params.front };
            let (reading, settled) =
                parse_flaser(&mut t, total, line, name, laser, no_return_override)?;
            let record = if rear {
                Record::RearLaser(reading)
            } else {
                Record::Laser(reading)
            };
            Line::Record(record, settled)
        }
        "ROBOTLASER1" | "ROBOTLASER2" => {
            let reading = parse_robotlaser(&mut t, total, line, name, no_return_override)?;
            let record = if name == "ROBOTLASER2" {
                Record::RearLaser(reading)
            } else {
                Record::Laser(reading)
            };
            Line::Record(record, true)
        }
        "ODOM" => {
            const LAYOUT: &str = "ODOM x y theta tv rv accel ipc_timestamp host logger_timestamp";
            if total != 10 {
                return Err(token_count_error("ODOM", LAYOUT, 10, total));
            }
            let odom_from_robot = t.pose(["x", "y", "theta"])?;
            for field in ["tv", "rv", "accel"] {
                t.f64(field)?;
            }
            let timestamp = t.tail()?;
            Line::Record(
                Record::Odometry(OdometryReading {
                    timestamp,
                    odom_from_robot,
                    line,
                }),
                true,
            )
        }
        "TRUEPOS" => {
            const LAYOUT: &str = "TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta \
                                  ipc_timestamp host logger_timestamp";
            if total != 10 {
                return Err(token_count_error("TRUEPOS", LAYOUT, 10, total));
            }
            let world_from_robot = t.pose(["true_x", "true_y", "true_theta"])?;
            let odom_from_robot = t.pose(["odom_x", "odom_y", "odom_theta"])?;
            let timestamp = t.tail()?;
            Line::Record(
                Record::TruePose(TruePose {
                    timestamp,
                    world_from_robot,
                    odom_from_robot,
                    line,
                }),
                true,
            )
        }
        "PARAM" => {
            // Seen in the wild: `PARAM name value` (old logs), `PARAM name value host
            // logger_timestamp` (intel, aces: "nohost 0") and the full tail
            // `PARAM name value… ipc_timestamp host logger_timestamp`.
            let tokens: Vec<&str> = trimmed.split_ascii_whitespace().collect();
            let n = tokens.len();
            let number_at = |i: usize, field: &str| -> Result<(), String> {
                match parse_finite_f64(tokens[i]) {
                    Some(_) => Ok(()),
                    None => Err(format!(
                        "PARAM {field} (token {}): expected a finite number, found {}",
                        i + 1,
                        show(tokens[i])
                    )),
                }
            };
            let value_end = match n {
                3 => 3,
                5 => {
                    number_at(4, "logger_timestamp")?;
                    3
                }
                n if n >= 6 => {
                    number_at(n - 1, "logger_timestamp")?;
                    if parse_finite_f64(tokens[n - 3]).is_some() {
                        n - 3
                    } else {
                        n - 2
                    }
                }
                n => {
                    return Err(format!(
                        "PARAM: expected `PARAM name value [ipc_timestamp] host logger_timestamp`, \
                         found {n} tokens"
                    ));
                }
            };
            let param_name = tokens[1];
            let value = tokens[2..value_end].join(" ");
            params.apply(param_name, &value)?;
            Line::Record(
                Record::Param {
                    name: param_name.to_string(),
                    value,
                    line,
                },
                true,
            )
        }
        other if is_message_name(other) => Line::Unknown(other),
        other => {
            return Err(format!(
                "not a CARMEN message: first token is {}",
                show(other)
            ));
        }
    };
    Ok(record)
}

/// Beam layout of an FLASER/RLASER message, which carries no angles (see the
/// module docs of [`super`]).
pub(super) fn flaser_layout(n: usize, resolution: Option<f64>, fov: Option<f64>) -> (f64, f64) {
    let fov = fov.unwrap_or(PI);
    let step = match (resolution, n) {
        (Some(r), _) => r,
        (None, 180 | 181) => PI / 180.0,
        (None, 360 | 361) => PI / 360.0,
        (None, 1) => 0.0,
        (None, n) => fov / (n - 1) as f64,
    };
    (-fov / 2.0, step)
}

fn parse_flaser(
    t: &mut Tokens<'_>,
    total: usize,
    line: usize,
    name: &str,
    params: &LaserParams,
    no_return_override: Option<f64>,
) -> Result<(LaserReading, bool), String> {
    let n = t.count("num_readings", 1)?;
    let expected = n + 11;
    if total != expected {
        return Err(token_count_error(
            &format!("{name} with num_readings {n}"),
            "name, count, ranges, x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp",
            expected,
            total,
        ));
    }
    let ranges = t.ranges(n)?;
    let odom_from_laser = t.pose(["x", "y", "theta"])?;
    let odom_from_robot = t.pose(["odom_x", "odom_y", "odom_theta"])?;
    let timestamp = t.tail()?;
    // Logs whose laser pose is just a copy of the odometry carry the mounting only in
    // a PARAM; when the message has two different poses, it knows better.
    let robot_from_laser = if odom_from_laser == odom_from_robot {
        Pose2::new(params.offset_x.unwrap_or(0.0), 0.0, 0.0)
    } else {
        odom_from_robot.inverse() * odom_from_laser
    };
    let (angle_start, angle_step) = flaser_layout(n, params.resolution, params.fov);
    let settled = no_return_override.or(params.max_range);
    Ok((
        LaserReading {
            timestamp,
            scan: LaserScan {
                angle_start,
                angle_step,
                ranges,
                no_return_range: settled.map_or(f64::INFINITY, snap_to_f32),
            },
            odom_from_robot,
            robot_from_laser,
            line,
        },
        settled.is_some(),
    ))
}

fn parse_robotlaser(
    t: &mut Tokens<'_>,
    total: usize,
    line: usize,
    name: &str,
    no_return_override: Option<f64>,
) -> Result<LaserReading, String> {
    const LAYOUT: &str = "name, laser_type start_angle fov angular_res max_range accuracy \
        remission_mode, count, ranges, count, remissions, laser_x laser_y laser_theta robot_x \
        robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis ipc_timestamp \
        host logger_timestamp";
    // Fixed fields: name, 7 config, 2 counts, 6 pose, 5 motion, 3 tail.
    const FIXED: usize = 24;
    if total < FIXED + 1 {
        return Err(format!(
            "{name}: expected at least {} tokens ({LAYOUT}), found {total}",
            FIXED + 1
        ));
    }
    t.int("laser_type")?;
    let start_angle = t.f64("start_angle")?;
    t.f64("fov")?;
    let angular_res = t.f64("angular_res")?;
    let max_range = t.f64("max_range")?;
    if max_range <= 0.0 {
        return Err(format!(
            "max_range (token {}) must be positive, found {max_range}",
            t.index
        ));
    }
    t.f64("accuracy")?;
    t.int("remission_mode")?;
    let n = t.count("num_readings", 1)?;
    if total < n + FIXED {
        return Err(token_count_error(
            &format!("{name} with num_readings {n}"),
            LAYOUT,
            n + FIXED,
            total,
        ));
    }
    let ranges = t.ranges(n)?;
    let k = t.count("num_remissions", 0)?;
    if total != n + k + FIXED {
        return Err(token_count_error(
            &format!("{name} with num_readings {n} and num_remissions {k}"),
            LAYOUT,
            n + k + FIXED,
            total,
        ));
    }
    for _ in 0..k {
        t.f64("remission")?;
    }
    let odom_from_laser = t.pose(["laser_x", "laser_y", "laser_theta"])?;
    let odom_from_robot = t.pose(["robot_x", "robot_y", "robot_theta"])?;
    for field in [
        "tv",
        "rv",
        "forward_safety_dist",
        "side_safety_dist",
        "turn_axis",
    ] {
        t.f64(field)?;
    }
    let timestamp = t.tail()?;
    let robot_from_laser = if odom_from_laser == odom_from_robot {
        Pose2::IDENTITY
    } else {
        odom_from_robot.inverse() * odom_from_laser
    };
    Ok(LaserReading {
        timestamp,
        scan: LaserScan {
            angle_start: start_angle,
            angle_step: angular_res,
            ranges,
            no_return_range: snap_to_f32(no_return_override.unwrap_or(max_range)),
        },
        odom_from_robot,
        robot_from_laser,
        line,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Line<'_>, String> {
        parse_line(text, 7, &mut ParamState::default(), None)
    }

    fn laser(text: &str) -> LaserReading {
        match parse(text) {
            Ok(Line::Record(Record::Laser(l), _)) => l,
            Ok(_) => panic!("not a laser: {text}"),
            Err(e) => panic!("{e}: {text}"),
        }
    }

    #[test]
    fn flaser_fields_land_in_place() {
        let l = laser("FLASER 3 1.5 2.25 81.83 1.0 2.0 0.5 0.8 2.0 0.5 12.5 host 0.1");
        assert_eq!(l.scan.ranges, vec![1.5, 2.25, 81.83]);
        assert_eq!(l.timestamp, 12.5);
        assert_eq!(l.odom_from_robot, Pose2::new(0.8, 2.0, 0.5));
        assert!((l.robot_from_laser.x - 0.2 * 0.5f64.cos()).abs() < 1e-12);
        assert!((l.robot_from_laser.y + 0.2 * 0.5f64.sin()).abs() < 1e-12);
        assert_eq!(l.line, 7);
        assert_eq!(l.scan.angle_start, -PI / 2.0);
        assert_eq!(l.scan.angle_step, PI / 2.0);
        assert_eq!(l.scan.no_return_range, f64::INFINITY);
    }

    #[test]
    fn flaser_layouts_follow_carmen() {
        for (n, step) in [
            (180, PI / 180.0),
            (181, PI / 180.0),
            (360, PI / 360.0),
            (361, PI / 360.0),
            (91, PI / 90.0),
        ] {
            assert_eq!(flaser_layout(n, None, None), (-PI / 2.0, step), "n = {n}");
        }
        assert_eq!(flaser_layout(1, None, None).1, 0.0);
        let (start, step) =
            flaser_layout(401, Some(0.25f64.to_radians()), Some(100f64.to_radians()));
        assert!((start + 50f64.to_radians()).abs() < 1e-12);
        assert!((step - 0.25f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn params_set_offset_resolution_and_max_range() {
        let mut params = ParamState::default();
        for line in [
            "PARAM robot_frontlaser_offset 0.25 nohost 0",
            "PARAM laser_front_laser_resolution 0.5 nohost 0",
            "PARAM robot_front_laser_max_range 30.1 nohost 0",
            "PARAM robot_rearlaser_offset -0.3 nohost 0",
            "PARAM robot_use_laser on nohost 0",
        ] {
            assert!(matches!(
                parse_line(line, 1, &mut params, None),
                Ok(Line::Record(Record::Param { .. }, true))
            ));
        }
        let text = "FLASER 2 1.0 30.1 0 0 0 0 0 0 1.0 h 1.0";
        let Ok(Line::Record(Record::Laser(l), settled)) = parse_line(text, 1, &mut params, None)
        else {
            panic!()
        };
        assert!(settled);
        assert_eq!(l.robot_from_laser, Pose2::new(0.25, 0.0, 0.0));
        assert!((l.scan.angle_step - 0.5f64.to_radians()).abs() < 1e-15);
        assert!(
            !l.scan.is_return(l.scan.ranges[1]),
            "30.1 must be no return"
        );
        assert!(l.scan.is_return(l.scan.ranges[0]));
        let text = "RLASER 2 1.0 30.1 0 0 0 0 0 0 1.0 h 1.0";
        let Ok(Line::Record(Record::RearLaser(l), settled)) =
            parse_line(text, 1, &mut params, None)
        else {
            panic!()
        };
        assert!(!settled);
        assert_eq!(l.robot_from_laser, Pose2::new(-0.3, 0.0, 0.0));
        assert!(
            parse_line(
                "PARAM laser_front_laser_resolution abc h 0",
                1,
                &mut params,
                None
            )
            .is_err()
        );
        assert!(
            parse_line(
                "PARAM robot_front_laser_max_range -1 h 0",
                1,
                &mut params,
                None
            )
            .is_err()
        );
    }

    #[test]
    fn param_values_may_hold_spaces_and_timestamps_are_optional() {
        let Ok(Line::Record(Record::Param { name, value, .. }, _)) =
            parse("PARAM some_name a b c 1.0 host 2.0")
        else {
            panic!()
        };
        assert_eq!((name.as_str(), value.as_str()), ("some_name", "a b c"));
        let Ok(Line::Record(Record::Param { value, .. }, _)) = parse("PARAM x 5") else {
            panic!()
        };
        assert_eq!(value, "5");
        assert!(parse("PARAM x").is_err());
        assert!(parse("PARAM x 1 2").is_err());
        assert!(parse("PARAM x 1 h nan").is_err());
        let Ok(Line::Record(Record::Param { value, .. }, _)) = parse("PARAM x 0.0 nohost 0") else {
            panic!()
        };
        assert_eq!(value, "0.0");
        let Ok(Line::Record(Record::Param { value, .. }, _)) = parse("PARAM x a b nohost 0") else {
            panic!()
        };
        assert_eq!(value, "a b");
    }

    #[test]
    fn robotlaser_uses_its_own_angles_and_max_range() {
        let text = "ROBOTLASER1 0 -1.566433 3.141593 0.017453 81.900000 0.010000 0 3 1.0 81.91 81.9 \
                    0 0.425314 -0.000674 -0.003076 0.205315 0.000002 -0.003076 0 0 0 0 0 \
                    1232658641.501290 zoidberg2 163.284797";
        let l = laser(text);
        assert_eq!(l.scan.angle_start, -1.566433);
        assert_eq!(l.scan.angle_step, 0.017453);
        assert_eq!(l.timestamp, "1232658641.501290".parse::<f64>().unwrap());
        assert!(l.scan.is_return(1.0));
        assert!(!l.scan.is_return(81.91) && !l.scan.is_return(81.9));
        assert!(
            (l.robot_from_laser.x - 0.22).abs() < 1e-5,
            "{:?}",
            l.robot_from_laser
        );
        assert!(l.robot_from_laser.y.abs() < 1e-5 && l.robot_from_laser.theta.abs() < 1e-9);
        // Remissions shift the tail; the count check catches a wrong n_rem.
        let with_rem = text.replace(" 81.9 0 0.425314", " 81.9 2 5 6 0.425314");
        assert_eq!(laser(&with_rem).scan.ranges.len(), 3);
        let bad_rem = text.replace(" 81.9 0 0.425314", " 81.9 3 5 6 0.425314");
        assert!(parse(&bad_rem).unwrap_err().contains("num_remissions 3"));
    }

    #[test]
    fn bad_lines_say_what_is_wrong() {
        for (text, needle) in [
            ("FLASER 3 1 2 0 0 0 0 0 0 1 h 1", "expected 14 tokens"),
            ("FLASER 0 0 0 0 0 0 0 1 h 1", "outside 1..=10000"),
            ("FLASER 10001 1", "outside 1..=10000"),
            ("FLASER -3 1", "expected a count"),
            (
                "FLASER 2 1 -2 0 0 0 0 0 0 1 h 1",
                "beam 1 (token 4) is negative",
            ),
            ("FLASER 2 1 nan 0 0 0 0 0 0 1 h 1", "beam 1"),
            ("FLASER 2 1 inf 0 0 0 0 0 0 1 h 1", "beam 1"),
            ("FLASER 2 1 1e39 0 0 0 0 0 0 1 h 1", "beam 1"),
            ("FLASER 2 1 2 0 x 0 0 0 0 1 h 1", "y (token 6)"),
            ("FLASER 2 1 2 0 0 0 0 0 0 NaN h 1", "ipc_timestamp"),
            ("FLASER 2 1 2 0 0 0 0 0 0 1 h inf", "logger_timestamp"),
            ("ODOM 0 0 0 0 0 0 1 h", "expected 10 tokens"),
            ("ODOM 0 0 0 0 0 z 1 h 1", "accel"),
            ("TRUEPOS 0 0 0 0 0 0 1 h 1 1", "expected 10 tokens"),
            (
                "ROBOTLASER1 0 0 3 0.1 -5 0 0 1 1 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1",
                "max_range",
            ),
            (
                "ROBOTLASER1 0 0 3 0.1 5 0 0 1 1",
                "expected at least 25 tokens",
            ),
            ("\u{1}garbage", "not a CARMEN message"),
        ] {
            match parse(text) {
                Err(e) => assert!(e.contains(needle), "{text}: {e}"),
                Ok(_) => panic!("accepted {text}"),
            }
        }
    }

    #[test]
    fn comments_blanks_and_unknown_messages() {
        assert!(matches!(parse(""), Ok(Line::Blank)));
        assert!(matches!(parse("  \t "), Ok(Line::Blank)));
        assert!(matches!(parse("  # FLASER"), Ok(Line::Comment)));
        assert!(matches!(parse("NEFF 12.5"), Ok(Line::Unknown("NEFF"))));
        assert!(matches!(
            parse("NMEA-GGA 1 2 3"),
            Ok(Line::Unknown("NMEA-GGA"))
        ));
    }

    #[test]
    fn override_beats_params_and_message() {
        let mut params = ParamState::default();
        parse_line(
            "PARAM robot_front_laser_max_range 30 h 0",
            1,
            &mut params,
            None,
        )
        .unwrap();
        let Ok(Line::Record(Record::Laser(l), true)) =
            parse_line("FLASER 1 5 0 0 0 0 0 0 1 h 1", 1, &mut params, Some(4.5))
        else {
            panic!()
        };
        assert_eq!(l.scan.no_return_range, 4.5);
        let text = "ROBOTLASER1 0 0 3 0.1 5 0 0 1 1 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1";
        let Ok(Line::Record(Record::Laser(l), true)) = parse_line(text, 1, &mut params, Some(4.5))
        else {
            panic!()
        };
        assert_eq!(l.scan.no_return_range, 4.5);
    }
}

//! Writing CARMEN messages, for simulated logs that [`super::read_log`] reads back.
//!
//! Ranges are written with the shortest decimal that parses back to the same `f32`,
//! so they round-trip bit for bit. Poses and timestamps use CARMEN's six decimals
//! (micrometres, microradians, microseconds); a value that was itself read from six
//! decimals is written back unchanged. `robot_from_laser` comes back recomputed from
//! two rounded poses, so within about 1e-6.
//!
//! The writers refuse (with [`io::ErrorKind::InvalidInput`]) what the reader would
//! reject or misread: empty or over-long scans, negative or non-finite numbers, a
//! host name that is not one token, and, for FLASER, a beam layout other than the
//! CARMEN default for its beam count (FLASER has no angle fields; use
//! [`write_robotlaser`] for any other layout).

use std::io::{self, Write};

use emslam_core::Pose2;

use super::parse::{MAX_BEAMS, flaser_layout};
use super::{LaserReading, OdometryReading, TruePose};

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

fn check_host(host: &str) -> io::Result<()> {
    if host.is_empty()
        || host
            .bytes()
            .any(|b| b.is_ascii_whitespace() || b.is_ascii_control())
    {
        return Err(invalid(format!(
            "host name must be one token, got {host:?}"
        )));
    }
    Ok(())
}

fn check_finite(what: &str, values: &[f64]) -> io::Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(invalid(format!("{what} must be finite, got {values:?}")))
    }
}

fn check_pose(what: &str, p: &Pose2) -> io::Result<()> {
    check_finite(what, &[p.x, p.y, p.theta])
}

fn check_laser(r: &LaserReading) -> io::Result<()> {
    let n = r.scan.ranges.len();
    if !(1..=MAX_BEAMS).contains(&n) {
        return Err(invalid(format!(
            "a laser message needs 1..={MAX_BEAMS} beams, got {n}"
        )));
    }
    if let Some((i, v)) = r
        .scan
        .ranges
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
    {
        return Err(invalid(format!(
            "range of beam {i} must be finite and >= 0, got {v}"
        )));
    }
    check_finite("timestamp", &[r.timestamp])?;
    check_pose("odom_from_robot", &r.odom_from_robot)?;
    check_pose("robot_from_laser", &r.robot_from_laser)
}

fn write_ranges(w: &mut impl Write, ranges: &[f32]) -> io::Result<()> {
    write!(w, "{}", ranges.len())?;
    for r in ranges {
        write!(w, " {r}")?;
    }
    Ok(())
}

fn write_pose(w: &mut impl Write, p: &Pose2) -> io::Result<()> {
    write!(w, " {:.6} {:.6} {:.6}", p.x, p.y, p.theta)
}

fn write_tail(w: &mut impl Write, timestamp: f64, host: &str) -> io::Result<()> {
    // The logger timestamp is the same clock here: a simulator has only one.
    writeln!(w, " {timestamp:.6} {host} {timestamp:.6}")
}

/// Writes an `FLASER` line for a front laser reading.
///
/// # Errors
/// `InvalidInput` for a reading the reader would reject, or whose beam layout is not
/// the CARMEN default for its beam count (FLASER has no angle fields, so the reader
/// would lay it out differently; use [`write_robotlaser`]), otherwise whatever `w`
/// returns. See "Writing" in the [module docs](super).
pub fn write_flaser(w: &mut impl Write, r: &LaserReading, host: &str) -> io::Result<()> {
    check_laser(r)?;
    check_host(host)?;
    let (start, step) = flaser_layout(r.scan.ranges.len(), None, None);
    if (r.scan.angle_start - start).abs() > 1e-9 || (r.scan.angle_step - step).abs() > 1e-9 {
        return Err(invalid(format!(
            "FLASER cannot carry a layout of start {} step {} for {} beams (the reader assumes \
             start {start} step {step}); write ROBOTLASER1 instead",
            r.scan.angle_start,
            r.scan.angle_step,
            r.scan.ranges.len()
        )));
    }
    let odom_from_laser = r.odom_from_robot * r.robot_from_laser;
    write!(w, "FLASER ")?;
    write_ranges(w, &r.scan.ranges)?;
    write_pose(w, &odom_from_laser)?;
    write_pose(w, &r.odom_from_robot)?;
    write_tail(w, r.timestamp, host)
}

/// Writes a `ROBOTLASER1` line, which carries the beam layout and the no-return
/// range (as `max_range`) explicitly; velocities and safety distances are zero.
///
/// # Errors
/// `InvalidInput` for a reading the reader would reject, or a non-finite
/// `no_return_range` (the reader needs a number), otherwise whatever `w` returns.
pub fn write_robotlaser(w: &mut impl Write, r: &LaserReading, host: &str) -> io::Result<()> {
    check_laser(r)?;
    check_host(host)?;
    let s = &r.scan;
    check_finite("angle_start and angle_step", &[s.angle_start, s.angle_step])?;
    if !(s.no_return_range.is_finite() && s.no_return_range > 0.0) {
        return Err(invalid(format!(
            "ROBOTLASER1 needs a finite positive no_return_range, got {}",
            s.no_return_range
        )));
    }
    let fov = s.angle_step * (s.ranges.len() - 1) as f64;
    let odom_from_laser = r.odom_from_robot * r.robot_from_laser;
    // Angles and max range at full precision: they define every bearing.
    write!(
        w,
        "ROBOTLASER1 0 {} {} {} {} 0.010000 0 ",
        s.angle_start, fov, s.angle_step, s.no_return_range
    )?;
    write_ranges(w, &s.ranges)?;
    write!(w, " 0")?;
    write_pose(w, &odom_from_laser)?;
    write_pose(w, &r.odom_from_robot)?;
    write!(w, " 0 0 0 0 0")?;
    write_tail(w, r.timestamp, host)
}

/// Writes an `ODOM` line (velocities and acceleration zero).
///
/// # Errors
/// `InvalidInput` for non-finite values or a bad host name, otherwise whatever `w`
/// returns.
pub fn write_odom(w: &mut impl Write, r: &OdometryReading, host: &str) -> io::Result<()> {
    check_host(host)?;
    check_finite("timestamp", &[r.timestamp])?;
    check_pose("odom_from_robot", &r.odom_from_robot)?;
    write!(w, "ODOM")?;
    write_pose(w, &r.odom_from_robot)?;
    write!(w, " 0 0 0")?;
    write_tail(w, r.timestamp, host)
}

/// Writes a `TRUEPOS` line.
///
/// # Errors
/// `InvalidInput` for non-finite values or a bad host name, otherwise whatever `w`
/// returns.
pub fn write_truepos(w: &mut impl Write, t: &TruePose, host: &str) -> io::Result<()> {
    check_host(host)?;
    check_finite("timestamp", &[t.timestamp])?;
    check_pose("world_from_robot", &t.world_from_robot)?;
    check_pose("odom_from_robot", &t.odom_from_robot)?;
    write!(w, "TRUEPOS")?;
    write_pose(w, &t.world_from_robot)?;
    write_pose(w, &t.odom_from_robot)?;
    write_tail(w, t.timestamp, host)
}

/// Writes a `PARAM` line, e.g. `robot_front_laser_max_range` so that FLASER
/// readings of a simulated log get their no-return range back.
///
/// # Errors
/// `InvalidInput` for a name that is not one token, a value with a line break or
/// a bad host name, otherwise whatever `w` returns.
pub fn write_param(
    w: &mut impl Write,
    name: &str,
    value: &str,
    timestamp: f64,
    host: &str,
) -> io::Result<()> {
    check_host(host)?;
    check_finite("timestamp", &[timestamp])?;
    if name.is_empty() || !name.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(invalid(format!(
            "PARAM name must be one token, got {name:?}"
        )));
    }
    if value.trim().is_empty() || value.bytes().any(|b| b == b'\n' || b == b'\r') {
        return Err(invalid(format!(
            "PARAM value must be one line of text, got {value:?}"
        )));
    }
    write!(w, "PARAM {name} {}", value.trim())?;
    write_tail(w, timestamp, host)
}

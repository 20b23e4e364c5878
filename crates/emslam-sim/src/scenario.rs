//! Scenarios: everything a simulated run depends on, in one TOML file.
//!
//! A scenario names a world (built-in, or an occupancy image), the laser, the
//! odometry noise, the robot's limits and rates, the path, a time cap and a seed.
//! Its sections mirror the modules ([`crate::sensor`], [`crate::robot`]). Parsing
//! validates everything, so a [`Scenario`] in hand is always runnable; errors name
//! the offending field (`laser.beams`, `robot.max_speed_mps`, …), and TOML syntax
//! errors carry their line and column.
//!
//! ```toml
//! name = "loop"
//! seed = 1
//! duration_s = 1200.0
//!
//! [world]
//! kind = "builtin"          # or: kind = "image", path = "map.png",
//! name = "loop"             #     resolution = 0.05, origin = [-10.0, -10.0]
//!
//! [laser]                   # any field left out takes its default
//! beams = 181
//! range_sigma = 0.01
//!
//! [odometry]                # all four, or the whole table left out
//! srr = 0.05
//! srt = 0.01
//! str = 0.01
//! stt = 0.05
//!
//! [robot]
//! max_speed_mps = 1.0
//!
//! [path]
//! builtin = "loop"          # or: waypoints = [[0.0, 0.0], [5.0, 0.0]]
//! laps = 2
//! closed = true
//! ```
//!
//! The built-in scenarios ship as files in `crates/emslam-sim/scenarios/` and as
//! [`BUILTIN_SCENARIO_TOML`]; [`Scenario::builtin`] builds the same values in code.

use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};

use emslam_core::{OdometryNoise, Pose2};
use serde::{Deserialize, Serialize};

use crate::robot::RobotConfig;
use crate::sensor::LaserConfig;
use crate::world::builtin::{BUILTIN_WORLDS, DEFAULT_CIRCLE_RADIUS, builtin_waypoints};

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The text is not valid TOML, or does not have the scenario's shape; the
    /// message carries the line and column.
    #[error("scenario{}: {source}", origin.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Toml {
        /// The file, when read from one.
        origin: Option<PathBuf>,
        /// The parser's error.
        source: toml::de::Error,
    },
    /// A value is out of range, non-finite or unknown.
    #[error("scenario field `{field}` {reason}")]
    Invalid {
        /// Dotted path of the field, such as `laser.beams`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A value in a scenario file is refused ([`ScenarioError::Invalid`] with the file).
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        source: Box<ScenarioError>,
    },
    /// The scenario file could not be read.
    #[error("cannot read scenario {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl ScenarioError {
    fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ScenarioError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The dotted field name, for [`ScenarioError::Invalid`].
    pub fn field(&self) -> Option<&str> {
        match self {
            ScenarioError::Invalid { field, .. } => Some(field),
            ScenarioError::InFile { source, .. } => source.field(),
            _ => None,
        }
    }
}

/// Where the world comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WorldSpec {
    /// One of [`BUILTIN_WORLDS`].
    Builtin {
        /// The world's name.
        name: String,
        /// Radius of the `circle` world, metres (default 5); not allowed for others.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        radius: Option<f64>,
    },
    /// An occupancy image (PNG or PGM), dark pixels (< 128) occupied.
    Image {
        /// The image file; a relative path is relative to the scenario file.
        path: PathBuf,
        /// Metres per pixel.
        resolution: f64,
        /// World position of the image's lower-left corner, metres.
        origin: [f64; 2],
    },
}

/// The route the robot drives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// A built-in path (see [`builtin_waypoints`]); exclusive with `waypoints`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub builtin: Option<String>,
    /// Waypoints `[x, y]`, world frame, metres; exclusive with `builtin`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<[f64; 2]>>,
    /// How many times the route is driven, 1 to 1000.
    #[serde(default = "one")]
    pub laps: u32,
    /// Whether the route returns to its first waypoint after the last lap.
    #[serde(default)]
    pub closed: bool,
    /// Initial heading, radians; by default the robot faces its second waypoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_heading_rad: Option<f64>,
}

fn one() -> u32 {
    1
}

impl PathSpec {
    /// The waypoints this spec names, world frame, metres.
    pub fn resolve_waypoints(&self) -> Result<Vec<[f64; 2]>, ScenarioError> {
        match (&self.builtin, &self.waypoints) {
            (Some(name), None) => builtin_waypoints(name).ok_or_else(|| {
                ScenarioError::invalid(
                    "path.builtin",
                    format!("is {name:?}, not one of {BUILTIN_WORLDS:?}"),
                )
            }),
            (None, Some(w)) => Ok(w.clone()),
            (Some(_), Some(_)) => Err(ScenarioError::invalid(
                "path",
                "has both `builtin` and `waypoints`; give one",
            )),
            (None, None) => Err(ScenarioError::invalid(
                "path",
                "needs `builtin` or `waypoints`",
            )),
        }
    }

    /// The pose the robot starts at: the first waypoint, facing the second (or
    /// `start_heading_rad`).
    pub fn start_pose(&self) -> Result<Pose2, ScenarioError> {
        let w = self.resolve_waypoints()?;
        let first = *w
            .first()
            .ok_or_else(|| ScenarioError::invalid("path.waypoints", "is empty"))?;
        let heading = match (self.start_heading_rad, w.iter().find(|p| **p != first)) {
            (Some(h), _) => h,
            (None, Some(next)) => (next[1] - first[1]).atan2(next[0] - first[0]),
            (None, None) => 0.0,
        };
        Ok(Pose2::new(first[0], first[1], heading))
    }
}

/// Serde mirror of [`OdometryNoise`], which lives in `emslam-core` without serde.
#[derive(Serialize, Deserialize)]
#[serde(remote = "OdometryNoise", deny_unknown_fields)]
struct OdometryNoiseDef {
    srr: f64,
    srt: f64,
    str: f64,
    stt: f64,
}

/// Everything a simulated run depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A label for reports and file names.
    #[serde(default)]
    pub name: String,
    /// Seed of every random draw (laser and odometry noise use separate streams).
    #[serde(default)]
    pub seed: u64,
    /// Cap on simulated time, seconds: the run stops here even if the path is not
    /// finished.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// The world.
    pub world: WorldSpec,
    /// The laser.
    #[serde(default)]
    pub laser: LaserConfig,
    /// The odometry's error model, applied once per scan.
    #[serde(default = "default_odometry", with = "OdometryNoiseDef")]
    pub odometry: OdometryNoise,
    /// The robot.
    #[serde(default)]
    pub robot: RobotConfig,
    /// The route.
    pub path: PathSpec,
}

fn default_duration() -> f64 {
    3600.0
}

/// Odometry noise of the built-in scenarios: a few centimetres per metre and a
/// few degrees per turn, the drift of a real wheelchair-sized robot. GMapping's
/// defaults ([`OdometryNoise::default`], tuned to over-estimate for a filter) would
/// drift tens of metres in one lap and make every loop a kidnapping.
pub const DEFAULT_ODOMETRY: OdometryNoise = OdometryNoise {
    srr: 0.05,
    srt: 0.01,
    str: 0.01,
    stt: 0.05,
};

fn default_odometry() -> OdometryNoise {
    DEFAULT_ODOMETRY
}

/// The built-in scenarios as TOML, `(name, text)`: the files in
/// `crates/emslam-sim/scenarios/`.
pub const BUILTIN_SCENARIO_TOML: [(&str, &str); 4] = [
    ("loop", include_str!("../scenarios/loop.toml")),
    ("rooms", include_str!("../scenarios/rooms.toml")),
    ("circle", include_str!("../scenarios/circle.toml")),
    ("branches", include_str!("../scenarios/branches.toml")),
];

impl Scenario {
    /// A built-in scenario by world name (one of [`BUILTIN_WORLDS`]):
    ///
    /// * `loop`: two laps of the corridor ring, starting in the south corridor,
    ///   SICK laser 10 cm ahead of the axle;
    /// * `rooms`: a tour of the office floor at 0.5 m/s, into every room and back;
    /// * `circle`: a robot standing at the centre of a 5 m round room with a 360°,
    ///   360-beam range sensor, one scan (Appendix A);
    /// * `branches`: one lap of the exploration world's big loop.
    pub fn builtin(name: &str) -> Option<Scenario> {
        let laser = LaserConfig {
            offset: Pose2::new(0.1, 0.0, 0.0),
            ..LaserConfig::default()
        };
        let path = |laps, closed| PathSpec {
            builtin: Some(name.to_string()),
            waypoints: None,
            laps,
            closed,
            start_heading_rad: None,
        };
        let base = |duration_s, laser, robot, path| Scenario {
            name: name.to_string(),
            seed: 1,
            duration_s,
            world: WorldSpec::Builtin {
                name: name.to_string(),
                radius: None,
            },
            laser,
            odometry: DEFAULT_ODOMETRY,
            robot,
            path,
        };
        match name {
            "loop" => Some(base(1200.0, laser, RobotConfig::default(), path(2, true))),
            "rooms" => Some(base(
                600.0,
                laser,
                RobotConfig {
                    max_speed_mps: 0.5,
                    lookahead_m: 0.5,
                    ..RobotConfig::default()
                },
                path(1, false),
            )),
            "circle" => Some(Scenario {
                world: WorldSpec::Builtin {
                    name: name.to_string(),
                    radius: Some(DEFAULT_CIRCLE_RADIUS),
                },
                ..base(
                    1.0,
                    LaserConfig {
                        fov_rad: TAU,
                        beams: 360,
                        ..LaserConfig::default()
                    },
                    RobotConfig::default(),
                    path(1, false),
                )
            }),
            "branches" => Some(base(600.0, laser, RobotConfig::default(), path(1, true))),
            _ => None,
        }
    }

    /// Parses and validates a scenario. Relative image paths stay as written (see
    /// [`Scenario::from_toml_file`] to resolve them against a file's folder).
    pub fn from_toml_str(text: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|source| ScenarioError::Toml {
            origin: None,
            source,
        })?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file; a relative image path in it
    /// is taken relative to the file's folder.
    pub fn from_toml_file(path: &Path) -> Result<Scenario, ScenarioError> {
        let io = |source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = std::fs::read(path).map_err(io)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "not UTF-8 text (invalid byte at offset {})",
                    e.utf8_error().valid_up_to()
                ),
            ))
        })?;
        let mut scenario: Scenario =
            toml::from_str(&text).map_err(|source| ScenarioError::Toml {
                origin: Some(path.to_path_buf()),
                source,
            })?;
        if let WorldSpec::Image { path: image, .. } = &mut scenario.world
            && image.is_relative()
            && let Some(dir) = path.parent()
        {
            *image = dir.join(&*image);
        }
        scenario.validate().map_err(|e| ScenarioError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        Ok(scenario)
    }

    /// The scenario as TOML, which [`Scenario::from_toml_str`] reads back equal.
    pub fn to_toml_string(&self) -> String {
        // Every field is a number, string, bool, array or table: serialising a
        // scenario cannot fail.
        toml::to_string_pretty(self)
            .unwrap_or_else(|e| format!("# cannot serialise scenario: {e}\n"))
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(ScenarioError::invalid(
                "duration_s",
                format!("must be positive and finite, got {}", self.duration_s),
            ));
        }
        match &self.world {
            WorldSpec::Builtin { name, radius } => {
                if !BUILTIN_WORLDS.contains(&name.as_str()) {
                    return Err(ScenarioError::invalid(
                        "world.name",
                        format!("is {name:?}, not one of {BUILTIN_WORLDS:?}"),
                    ));
                }
                match radius {
                    Some(_) if name != "circle" => {
                        return Err(ScenarioError::invalid(
                            "world.radius",
                            "applies only to the circle world",
                        ));
                    }
                    Some(r) if !(r.is_finite() && *r > 0.0 && *r <= 1000.0) => {
                        return Err(ScenarioError::invalid(
                            "world.radius",
                            format!("must be in (0, 1000] m, got {r}"),
                        ));
                    }
                    _ => {}
                }
            }
            WorldSpec::Image {
                path,
                resolution,
                origin,
            } => {
                if path.as_os_str().is_empty() {
                    return Err(ScenarioError::invalid("world.path", "is empty"));
                }
                if !(resolution.is_finite() && *resolution > 0.0 && *resolution <= 100.0) {
                    return Err(ScenarioError::invalid(
                        "world.resolution",
                        format!("must be in (0, 100] m/pixel, got {resolution}"),
                    ));
                }
                if !origin.iter().all(|v| v.is_finite()) {
                    return Err(ScenarioError::invalid("world.origin", "must be finite"));
                }
            }
        }
        self.laser
            .validate()
            .map_err(|(field, reason)| ScenarioError::invalid(field, reason))?;
        if let Err(reason) = self.odometry.validate() {
            // The core's message starts with the parameter's name.
            let param = reason.split_whitespace().next().unwrap_or("");
            return Err(ScenarioError::invalid(format!("odometry.{param}"), reason));
        }
        self.robot
            .validate()
            .map_err(|(field, reason)| ScenarioError::invalid(field, reason))?;
        let steps = self.duration_s * self.robot.scan_hz;
        if steps > 1e7 {
            return Err(ScenarioError::invalid(
                "duration_s",
                format!("gives {steps:.0} scans at robot.scan_hz; at most 10 000 000"),
            ));
        }

        let waypoints = self.path.resolve_waypoints()?;
        if waypoints.is_empty() {
            return Err(ScenarioError::invalid("path.waypoints", "is empty"));
        }
        if waypoints.len() > 100_000 {
            return Err(ScenarioError::invalid(
                "path.waypoints",
                "has more than 100 000 points",
            ));
        }
        if let Some(i) = waypoints
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(ScenarioError::invalid(
                format!("path.waypoints[{i}]"),
                "is not finite",
            ));
        }
        if !(1..=1000).contains(&self.path.laps) {
            return Err(ScenarioError::invalid(
                "path.laps",
                format!("must be in 1..=1000, got {}", self.path.laps),
            ));
        }
        if let Some(h) = self.path.start_heading_rad
            && !(h.is_finite() && h.abs() <= 4.0 * PI)
        {
            return Err(ScenarioError::invalid(
                "path.start_heading_rad",
                format!("must be finite, within ±4π, got {h}"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_minimal_scenario_takes_defaults() {
        let s = Scenario::from_toml_str(
            "[world]\nkind = \"builtin\"\nname = \"loop\"\n[path]\nbuiltin = \"loop\"\n",
        )
        .unwrap();
        assert_eq!(s.laser, LaserConfig::default());
        assert_eq!(s.odometry, DEFAULT_ODOMETRY);
        assert_eq!(s.path.laps, 1);
    }

    #[test]
    fn builtins_round_trip_through_toml() {
        for name in BUILTIN_WORLDS {
            let s = Scenario::builtin(name).unwrap();
            s.validate().unwrap();
            let back = Scenario::from_toml_str(&s.to_toml_string()).unwrap();
            assert_eq!(back, s, "{name}");
        }
    }

    #[test]
    fn image_paths_are_relative_to_the_file() {
        let dir = std::env::temp_dir().join(format!("emslam-sim-scn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("s.toml");
        std::fs::write(
            &file,
            "[world]\nkind = \"image\"\npath = \"map.png\"\nresolution = 0.05\norigin = [0.0, 0.0]\n[path]\nwaypoints = [[0.0, 0.0]]\n",
        )
        .unwrap();
        let s = Scenario::from_toml_file(&file).unwrap();
        assert_eq!(
            s.world,
            WorldSpec::Image {
                path: dir.join("map.png"),
                resolution: 0.05,
                origin: [0.0, 0.0]
            }
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

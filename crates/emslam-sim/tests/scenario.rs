//! Scenario files: the shipped ones equal the built-ins; bad ones are refused
//! with the field named.

use std::path::PathBuf;

use emslam_sim::scenario::{BUILTIN_SCENARIO_TOML, WorldSpec};
use emslam_sim::{BUILTIN_WORLDS, Scenario, ScenarioError};

fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

#[test]
fn shipped_files_equal_the_builtins() {
    for name in BUILTIN_WORLDS {
        let file = scenarios_dir().join(format!("{name}.toml"));
        let from_file = Scenario::from_toml_file(&file).unwrap();
        assert_eq!(
            from_file,
            Scenario::builtin(name).unwrap(),
            "{}",
            file.display()
        );
        let (_, text) = BUILTIN_SCENARIO_TOML
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap();
        assert_eq!(Scenario::from_toml_str(text).unwrap(), from_file);
    }
    // Every file in the folder is a built-in.
    let count = std::fs::read_dir(scenarios_dir()).unwrap().count();
    assert_eq!(count, BUILTIN_WORLDS.len());
    assert!(Scenario::builtin("atlantis").is_none());
}

/// The loop scenario with one line replaced.
fn loop_with(key: &str, line: &str) -> String {
    let text = BUILTIN_SCENARIO_TOML[0].1;
    let mut found = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.split('=').next().map(str::trim) == Some(key) && !found {
                found = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(found, "no line for {key}");
    out.join("\n")
}

fn field_of(text: &str) -> String {
    match Scenario::from_toml_str(text) {
        Err(ScenarioError::Invalid { field, reason }) => {
            // The message names the field too.
            let msg = ScenarioError::Invalid {
                field: field.clone(),
                reason,
            }
            .to_string();
            assert!(msg.contains(&field), "{msg}");
            field
        }
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn absurd_values_name_their_field() {
    let cases = [
        (
            "max_speed_mps",
            "max_speed_mps = -1.0",
            "robot.max_speed_mps",
        ),
        (
            "max_speed_mps",
            "max_speed_mps = 0.0",
            "robot.max_speed_mps",
        ),
        ("scan_hz", "scan_hz = inf", "robot.scan_hz"),
        ("beams", "beams = 0", "laser.beams"),
        ("beams", "beams = 10001", "laser.beams"),
        ("range_sigma", "range_sigma = nan", "laser.range_sigma"),
        ("max_range", "max_range = -3.0", "laser.max_range"),
        (
            "no_return_value",
            "no_return_value = 10.0",
            "laser.no_return_value",
        ),
        ("fov_rad", "fov_rad = 7.0", "laser.fov_rad"),
        ("offset", "offset = [0.0, nan, 0.0]", "laser.offset"),
        ("srr", "srr = -0.1", "odometry.srr"),
        ("stt", "stt = nan", "odometry.stt"),
        ("duration_s", "duration_s = -5.0", "duration_s"),
        ("duration_s", "duration_s = 1e9", "duration_s"),
        ("laps", "laps = 0", "path.laps"),
        ("builtin", "builtin = \"nowhere\"", "path.builtin"),
        ("builtin", "waypoints = []", "path.waypoints"),
        (
            "builtin",
            "builtin = \"loop\"\nwaypoints = [[0.0, 0.0]]",
            "path",
        ),
        ("name", "name = \"atlantis\"", "world.name"),
    ];
    for (key, line, field) in cases {
        // `name` appears at the top level first; the world's name is under [world].
        let text = if key == "name" {
            BUILTIN_SCENARIO_TOML[0].1.replace(
                "kind = \"builtin\"\nname = \"loop\"",
                &format!("kind = \"builtin\"\n{line}"),
            )
        } else if line.starts_with("waypoints") {
            BUILTIN_SCENARIO_TOML[0]
                .1
                .replace("builtin = \"loop\"", line)
        } else {
            loop_with(key, line)
        };
        assert_eq!(field_of(&text), field, "{line}");
    }
}

#[test]
fn empty_and_non_finite_waypoints_are_refused() {
    let base = "[world]\nkind = \"builtin\"\nname = \"rooms\"\n[path]\n";
    assert_eq!(
        field_of(&format!("{base}waypoints = []\n")),
        "path.waypoints"
    );
    assert_eq!(
        field_of(&format!("{base}waypoints = [[0.0, 0.0], [1.0, nan]]\n")),
        "path.waypoints[1]"
    );
    assert_eq!(field_of(&format!("{base}\n")), "path");
}

#[test]
fn world_parameters_are_checked() {
    let circle = |radius: &str| {
        format!(
            "[world]\nkind = \"builtin\"\nname = \"circle\"\nradius = {radius}\n[path]\nbuiltin = \"circle\"\n"
        )
    };
    assert!(Scenario::from_toml_str(&circle("2.5")).is_ok());
    assert_eq!(field_of(&circle("-1.0")), "world.radius");
    assert_eq!(field_of(&circle("nan")), "world.radius");
    let loop_radius =
        "[world]\nkind = \"builtin\"\nname = \"loop\"\nradius = 3.0\n[path]\nbuiltin = \"loop\"\n";
    assert_eq!(field_of(loop_radius), "world.radius");
    let image = |res: &str| {
        format!(
            "[world]\nkind = \"image\"\npath = \"m.png\"\nresolution = {res}\norigin = [0.0, 0.0]\n[path]\nwaypoints = [[0.0, 0.0]]\n"
        )
    };
    assert!(matches!(
        Scenario::from_toml_str(&image("0.05")).unwrap().world,
        WorldSpec::Image { .. }
    ));
    assert_eq!(field_of(&image("0.0")), "world.resolution");
}

#[test]
fn syntax_and_shape_errors_say_where() {
    // A typo'd field is refused, not ignored.
    let typo = loop_with("beams", "beamz = 181");
    let err = Scenario::from_toml_str(&typo).unwrap_err();
    assert!(matches!(err, ScenarioError::Toml { .. }));
    assert!(err.to_string().contains("beamz"), "{err}");
    // A syntax error carries its line.
    let broken = loop_with("beams", "beams = = 181");
    let err = Scenario::from_toml_str(&broken).unwrap_err().to_string();
    let line = BUILTIN_SCENARIO_TOML[0]
        .1
        .lines()
        .position(|l| l.starts_with("beams"))
        .unwrap()
        + 1;
    assert!(err.contains(&format!("line {line}")), "{err}");
    // An unknown world kind.
    let err = Scenario::from_toml_str("[world]\nkind = \"dream\"\n[path]\nbuiltin = \"loop\"\n")
        .unwrap_err();
    assert!(err.to_string().contains("dream"), "{err}");
    // A missing file.
    let err = Scenario::from_toml_file(&scenarios_dir().join("missing.toml")).unwrap_err();
    assert!(matches!(err, ScenarioError::Io { .. }), "{err}");
}

//! The ROS 2 messages emslam reads from bags (`sensor_msgs/msg/LaserScan`,
//! `nav_msgs/msg/Odometry`, `tf2_msgs/msg/TFMessage`) and writes into recordings
//! (those, `nav_msgs/msg/OccupancyGrid`, `geometry_msgs/msg/PoseArray`,
//! `nav_msgs/msg/Path` and emslam's own `emslam_msgs/msg/Uncertainty`), as CDR.
//!
//! Decoders keep only the fields the mapper uses and check that the message ends
//! where the type says it does, so a message of another type is an error rather
//! than garbage. The `ros2msg` definitions that go into an MCAP schema record (the
//! type, then every type it uses after a line of `=`, as rosbag2 writes them) are
//! the `*_DEFINITION` constants.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use super::geometry::Transform3;

/// `builtin_interfaces/Time` as nanoseconds since the epoch of the bag's clock.
pub type Nanos = i64;

/// `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// `stamp`, nanoseconds.
    pub stamp: Nanos,
    /// `frame_id`.
    pub frame_id: String,
}

/// `sensor_msgs/LaserScan`, without `intensities`.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserScanMsg {
    /// `header`.
    pub header: Header,
    /// Bearing of the first beam, radians.
    pub angle_min: f32,
    /// Bearing of the last beam, radians.
    pub angle_max: f32,
    /// Angle between beams, radians (negative for clockwise scanners).
    pub angle_increment: f32,
    /// Time between beams, seconds.
    pub time_increment: f32,
    /// Time between scans, seconds.
    pub scan_time: f32,
    /// Shortest valid range, metres.
    pub range_min: f32,
    /// Longest valid range, metres.
    pub range_max: f32,
    /// Ranges, metres (REP 117: `+inf` no return, `-inf` too close, NaN invalid).
    pub ranges: Vec<f32>,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Clone, Debug, PartialEq)]
pub struct TransformStamped {
    /// `header` (`frame_id` is the parent frame).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform3,
}

/// `nav_msgs/Odometry`, pose part only.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryMsg {
    /// `header` (`frame_id` is the odometry frame).
    pub header: Header,
    /// The body frame whose pose this is.
    pub child_frame_id: String,
    /// `odom_from_child`.
    pub pose: Transform3,
}

fn read_header(r: &mut CdrReader<'_>) -> Result<Header, CdrError> {
    let sec = r.i32()?;
    let nanosec = r.u32()?;
    if nanosec >= 1_000_000_000 {
        return Err(CdrError {
            offset: r.position() - 4,
            message: format!("stamp nanosec {nanosec} is not below 10^9"),
        });
    }
    Ok(Header {
        stamp: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
        frame_id: r.string()?.to_string(),
    })
}

fn read_transform(r: &mut CdrReader<'_>) -> Result<Transform3, CdrError> {
    Ok(Transform3 {
        translation: [r.f64()?, r.f64()?, r.f64()?],
        rotation: [r.f64()?, r.f64()?, r.f64()?, r.f64()?],
    })
}

/// Decodes a `sensor_msgs/msg/LaserScan`.
pub fn decode_laser_scan(bytes: &[u8]) -> Result<LaserScanMsg, CdrError> {
    let mut r = CdrReader::new(bytes)?;
    let header = read_header(&mut r)?;
    let msg = LaserScanMsg {
        header,
        angle_min: r.f32()?,
        angle_max: r.f32()?,
        angle_increment: r.f32()?,
        time_increment: r.f32()?,
        scan_time: r.f32()?,
        range_min: r.f32()?,
        range_max: r.f32()?,
        ranges: r.f32_sequence()?,
    };
    r.skip_sequence(4)?; // intensities
    r.finish()?;
    Ok(msg)
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
pub fn decode_tf_message(bytes: &[u8]) -> Result<Vec<TransformStamped>, CdrError> {
    let mut r = CdrReader::new(bytes)?;
    // A TransformStamped takes at least 8 (stamp) + 4 + 4 (two strings) + 56 bytes.
    let n = r.sequence_len(72)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = read_header(&mut r)?;
        let child_frame_id = r.string()?.to_string();
        let transform = read_transform(&mut r)?;
        out.push(TransformStamped {
            header,
            child_frame_id,
            transform,
        });
    }
    r.finish()?;
    Ok(out)
}

/// Decodes a `nav_msgs/msg/Odometry` (the twist is checked for length, not kept).
pub fn decode_odometry(bytes: &[u8]) -> Result<OdometryMsg, CdrError> {
    let mut r = CdrReader::new(bytes)?;
    let header = read_header(&mut r)?;
    let child_frame_id = r.string()?.to_string();
    let pose = read_transform(&mut r)?;
    r.skip_array(36, 8)?; // pose covariance
    r.skip_array(6 + 36, 8)?; // twist and its covariance
    r.finish()?;
    Ok(OdometryMsg {
        header,
        child_frame_id,
        pose,
    })
}

/// A `builtin_interfaces/Time` (seconds saturate at the `int32` range).
fn write_time(w: &mut CdrWriter, stamp: Nanos) {
    let sec = stamp.div_euclid(1_000_000_000);
    let nanosec = stamp.rem_euclid(1_000_000_000);
    w.i32(i32::try_from(sec).unwrap_or(if sec < 0 { i32::MIN } else { i32::MAX }));
    w.u32(nanosec as u32);
}

fn write_header(w: &mut CdrWriter, h: &Header) {
    write_time(w, h.stamp);
    w.string(&h.frame_id);
}

fn write_transform(w: &mut CdrWriter, t: &Transform3) {
    for v in t.translation.iter().chain(&t.rotation) {
        w.f64(*v);
    }
}

/// Encodes a `sensor_msgs/msg/LaserScan` with no intensities.
pub fn encode_laser_scan(m: &LaserScanMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(64 + 4 * m.ranges.len());
    write_header(&mut w, &m.header);
    for v in [
        m.angle_min,
        m.angle_max,
        m.angle_increment,
        m.time_increment,
        m.scan_time,
        m.range_min,
        m.range_max,
    ] {
        w.f32(v);
    }
    w.f32_sequence(&m.ranges);
    w.f32_sequence(&[]);
    w.into_bytes()
}

/// Encodes a `tf2_msgs/msg/TFMessage`.
pub fn encode_tf_message(transforms: &[TransformStamped]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(96 * transforms.len());
    w.sequence_len(transforms.len());
    for t in transforms {
        write_header(&mut w, &t.header);
        w.string(&t.child_frame_id);
        write_transform(&mut w, &t.transform);
    }
    w.into_bytes()
}

/// Encodes a `nav_msgs/msg/Odometry` with zero twist and covariances.
pub fn encode_odometry(m: &OdometryMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(720);
    write_header(&mut w, &m.header);
    w.string(&m.child_frame_id);
    write_transform(&mut w, &m.pose);
    for _ in 0..(36 + 6 + 36) {
        w.f64(0.0);
    }
    w.into_bytes()
}

/// A `nav_msgs/msg/OccupancyGrid`: row-major cells from the origin's corner, row 0
/// at the origin, values 0–100 (occupancy in percent) or −1 (unknown).
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGridMsg {
    /// `header` (also used as `info.map_load_time`).
    pub header: Header,
    /// Cell side, metres.
    pub resolution: f32,
    /// Cells per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of the corner of cell (0, 0) in the header's frame.
    pub origin: Transform3,
    /// `width × height` cells.
    pub data: Vec<i8>,
}

/// Encodes a `nav_msgs/msg/OccupancyGrid`.
pub fn encode_occupancy_grid(m: &OccupancyGridMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(128 + m.data.len());
    write_header(&mut w, &m.header);
    write_time(&mut w, m.header.stamp); // info.map_load_time
    w.f32(m.resolution);
    w.u32(m.width);
    w.u32(m.height);
    write_transform(&mut w, &m.origin);
    w.i8_sequence(&m.data);
    w.into_bytes()
}

/// Encodes a `geometry_msgs/msg/PoseArray`.
pub fn encode_pose_array(header: &Header, poses: &[Transform3]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(32 + 56 * poses.len());
    write_header(&mut w, header);
    w.sequence_len(poses.len());
    for p in poses {
        write_transform(&mut w, p);
    }
    w.into_bytes()
}

/// Encodes a `nav_msgs/msg/Path` (every pose stamped, in the path's frame).
pub fn encode_path(header: &Header, poses: &[(Nanos, Transform3)]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(32 + (80 + header.frame_id.len()) * poses.len());
    write_header(&mut w, header);
    w.sequence_len(poses.len());
    for (stamp, p) in poses {
        write_header(
            &mut w,
            &Header {
                stamp: *stamp,
                frame_id: header.frame_id.clone(),
            },
        );
        write_transform(&mut w, p);
    }
    w.into_bytes()
}

/// emslam's `emslam_msgs/msg/Uncertainty`: the measures of one filter update.
#[derive(Clone, Debug, PartialEq)]
pub struct UncertaintyMsg {
    /// `header`: the stamp of the scan that triggered the update.
    pub header: Header,
    /// Filter update number.
    pub update: u32,
    /// Index of the scan in the input.
    pub scan: u32,
    /// Odometry path length so far, metres.
    pub distance_m: f64,
    /// EMI, bits.
    pub emi_bits: f64,
    /// EMMI, bits per observed cell.
    pub emmi: f64,
    /// Observed cells of the expected map.
    pub em_observed_cells: u64,
    /// Joint path–map entropy, nats.
    pub joint_entropy_nats: f64,
    /// Path entropy, nats.
    pub path_entropy_nats: f64,
    /// Effective sample size after the update.
    pub n_eff: f64,
    /// Effective sample size before resampling.
    pub n_eff_before_resampling: f64,
    /// Area of the 99.7 % ellipse of the particles' x–y, m².
    pub particle_area_m2: f64,
    /// Whether the update resampled.
    pub resampled: bool,
    /// Loop-closure detectors that fired at this update: EMMI, N_eff, particle area.
    pub closure_emmi: bool,
    /// See `closure_emmi`.
    pub closure_n_eff: bool,
    /// See `closure_emmi`.
    pub closure_particle_area: bool,
}

/// Encodes an `emslam_msgs/msg/Uncertainty` (field order of
/// [`UNCERTAINTY_DEFINITION`]).
pub fn encode_uncertainty(m: &UncertaintyMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(160);
    write_header(&mut w, &m.header);
    w.u32(m.update);
    w.u32(m.scan);
    w.f64(m.distance_m);
    w.f64(m.emi_bits);
    w.f64(m.emmi);
    w.u64(m.em_observed_cells);
    w.f64(m.joint_entropy_nats);
    w.f64(m.path_entropy_nats);
    w.f64(m.n_eff);
    w.f64(m.n_eff_before_resampling);
    w.f64(m.particle_area_m2);
    w.bool(m.resampled);
    w.bool(m.closure_emmi);
    w.bool(m.closure_n_eff);
    w.bool(m.closure_particle_area);
    w.into_bytes()
}

const SEPARATOR: &str =
    "================================================================================\n";

const HEADER_MSG: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const TIME_MSG: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const POSE_MSG: &str = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n";
const POINT_MSG: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION_MSG: &str =
    "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";

/// A definition followed by its dependencies, each after a separator line.
fn with_dependencies(main: &str, deps: &[&str]) -> String {
    let mut s = main.to_string();
    for d in deps {
        s.push_str(SEPARATOR);
        s.push_str(d);
    }
    s
}

/// The `ros2msg` schema text of a message type emslam writes, by its full name.
pub fn definition(type_name: &str) -> Option<String> {
    Some(match type_name {
        "sensor_msgs/msg/LaserScan" => with_dependencies(
            "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n\
             float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n\
             float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
            &[HEADER_MSG, TIME_MSG],
        ),
        "tf2_msgs/msg/TFMessage" => with_dependencies(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\n\
                 string child_frame_id\nTransform transform\n",
                HEADER_MSG,
                TIME_MSG,
                "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n",
                "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
                QUATERNION_MSG,
            ],
        ),
        "nav_msgs/msg/OccupancyGrid" => with_dependencies(
            "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
            &[
                HEADER_MSG,
                TIME_MSG,
                "MSG: nav_msgs/MapMetaData\nbuiltin_interfaces/Time map_load_time\n\
                 float32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
                POSE_MSG,
                POINT_MSG,
                QUATERNION_MSG,
            ],
        ),
        "geometry_msgs/msg/PoseArray" => with_dependencies(
            "std_msgs/Header header\nPose[] poses\n",
            &[HEADER_MSG, TIME_MSG, POSE_MSG, POINT_MSG, QUATERNION_MSG],
        ),
        "nav_msgs/msg/Path" => with_dependencies(
            "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
            &[
                HEADER_MSG,
                TIME_MSG,
                "MSG: geometry_msgs/PoseStamped\nstd_msgs/Header header\nPose pose\n",
                POSE_MSG,
                POINT_MSG,
                QUATERNION_MSG,
            ],
        ),
        "nav_msgs/msg/Odometry" => with_dependencies(
            "std_msgs/Header header\nstring child_frame_id\n\
             geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[
                HEADER_MSG,
                TIME_MSG,
                "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n",
                POSE_MSG,
                POINT_MSG,
                QUATERNION_MSG,
                "MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n",
                "MSG: geometry_msgs/Twist\nVector3 linear\nVector3 angular\n",
                "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
            ],
        ),
        UNCERTAINTY_TYPE => with_dependencies(UNCERTAINTY_DEFINITION, &[HEADER_MSG, TIME_MSG]),
        _ => return None,
    })
}

/// The full name of emslam's measures message.
pub const UNCERTAINTY_TYPE: &str = "emslam_msgs/msg/Uncertainty";

/// The fields of `emslam_msgs/msg/Uncertainty`, in wire order.
pub const UNCERTAINTY_DEFINITION: &str = "\
# The uncertainty measures of one filter update (Blanco et al., IJRR 2008).
std_msgs/Header header
uint32 update
uint32 scan
float64 distance_m
float64 emi_bits
float64 emmi
uint64 em_observed_cells
float64 joint_entropy_nats
float64 path_entropy_nats
float64 n_eff
float64 n_eff_before_resampling
float64 particle_area_m2
bool resampled
bool closure_emmi
bool closure_n_eff
bool closure_particle_area
";

#[cfg(test)]
mod tests {
    use super::*;

    fn header(frame: &str) -> Header {
        Header {
            stamp: 1_232_658_478_161_285_000,
            frame_id: frame.into(),
        }
    }

    #[test]
    fn laser_scan_round_trips() {
        let m = LaserScanMsg {
            header: header("laser"),
            angle_min: -1.57,
            angle_max: 1.57,
            angle_increment: 0.0175,
            time_increment: 0.0,
            scan_time: 0.1,
            range_min: 0.02,
            range_max: 30.0,
            ranges: vec![1.0, f32::INFINITY, 2.5],
        };
        assert_eq!(decode_laser_scan(&encode_laser_scan(&m)).unwrap(), m);
        // Another type's bytes are not a scan.
        let tf = encode_tf_message(&[]);
        assert!(decode_laser_scan(&tf).is_err());
    }

    #[test]
    fn tf_and_odometry_round_trip() {
        let t = TransformStamped {
            header: header("odom"),
            child_frame_id: "base_link".into(),
            transform: Transform3 {
                translation: [1.0, 2.0, 0.0],
                rotation: [0.0, 0.0, 0.6, 0.8],
            },
        };
        let both = vec![t.clone(), t.clone()];
        assert_eq!(decode_tf_message(&encode_tf_message(&both)).unwrap(), both);
        let o = OdometryMsg {
            header: t.header.clone(),
            child_frame_id: t.child_frame_id.clone(),
            pose: t.transform,
        };
        assert_eq!(decode_odometry(&encode_odometry(&o)).unwrap(), o);
        // An Odometry is not a TFMessage, nor the other way round.
        assert!(decode_tf_message(&encode_odometry(&o)).is_err());
        assert!(decode_odometry(&encode_tf_message(&both)).is_err());
    }

    #[test]
    fn stamps_before_the_epoch_and_bad_nanoseconds() {
        let h = Header {
            stamp: -1_500_000_000,
            frame_id: String::new(),
        };
        let mut w = CdrWriter::new();
        write_header(&mut w, &h);
        let b = w.into_bytes();
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(read_header(&mut r).unwrap(), h);
        let mut w = CdrWriter::new();
        w.i32(0);
        w.u32(1_000_000_000);
        w.string("");
        let b = w.into_bytes();
        assert!(read_header(&mut CdrReader::new(&b).unwrap()).is_err());
    }

    #[test]
    fn every_written_type_has_a_definition() {
        for t in [
            "sensor_msgs/msg/LaserScan",
            "tf2_msgs/msg/TFMessage",
            "nav_msgs/msg/OccupancyGrid",
            "geometry_msgs/msg/PoseArray",
            "nav_msgs/msg/Path",
            "nav_msgs/msg/Odometry",
            UNCERTAINTY_TYPE,
        ] {
            let d = definition(t).unwrap();
            assert!(d.ends_with('\n'), "{t}");
        }
        assert!(definition("std_msgs/msg/String").is_none());
    }
}

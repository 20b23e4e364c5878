//! Recordings of a mapping run as MCAP files that Foxglove opens as they are, laid
//! out as rosbag2 writes MCAP: every message is a standard ROS 2 type in CDR,
//! with its `ros2msg` definition in the file's schema records, under the `ros2`
//! profile, stamped on the log's own clock (header stamps and MCAP log times alike).
//!
//! [`Recorder`] knows the message types, not the filter: the caller decides what to
//! publish when (see `emslam map --record`). Chunks are zstd-compressed on one
//! thread, so the same run always gives the same bytes. The file is written under a
//! temporary name next to its destination and renamed by [`Recorder::finish`], so
//! a run that fails leaves no half-written recording behind.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::mapimage::{MapImage, UNKNOWN_PIXEL};
use crate::ros::geometry::Transform3;
use crate::ros::msgs::{self, Header, LaserScanMsg, Nanos, OccupancyGridMsg, TransformStamped};

/// Why a recording could not be written.
#[derive(thiserror::Error, Debug)]
pub enum RecordError {
    /// The file could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The recording.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{path}: cannot write MCAP: {message}")]
    Mcap {
        /// The recording.
        path: String,
        /// What the writer said.
        message: String,
    },
    /// A stamp cannot be an MCAP log time (before 1970).
    #[error("{path}: stamp {stamp} ns is before 1970 and cannot be an MCAP log time")]
    Stamp {
        /// The recording.
        path: String,
        /// The stamp.
        stamp: Nanos,
    },
}

/// What went into a finished recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Size of the file, bytes.
    pub bytes: u64,
}

/// An MCAP file being written.
pub struct Recorder {
    path: PathBuf,
    tmp: tempfile::TempPath,
    writer: mcap::Writer<BufWriter<File>>,
    /// Channel id and schema type per topic.
    channels: BTreeMap<String, (u16, &'static str)>,
    schemas: BTreeMap<&'static str, u16>,
    messages: BTreeMap<String, u64>,
    sequence: u32,
}

impl Recorder {
    /// Starts a recording that [`Recorder::finish`] will leave at `path`.
    pub fn create(path: &Path) -> Result<Recorder, RecordError> {
        let name = path.display().to_string();
        let io = |source| RecordError::Io {
            path: name.clone(),
            source,
        };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let file = tempfile::Builder::new()
            .prefix(".emslam-record-")
            .suffix(".mcap.tmp")
            .tempfile_in(dir)
            .map_err(io)?;
        let (file, tmp) = file.into_parts();
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("emslam ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|e| RecordError::Mcap {
                path: name.clone(),
                message: e.to_string(),
            })?;
        Ok(Recorder {
            path: path.to_path_buf(),
            tmp,
            writer,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            messages: BTreeMap::new(),
            sequence: 0,
        })
    }

    fn mcap_error(&self, e: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// Writes one serialized message of `type_name` on `topic` at `stamp`.
    fn write(
        &mut self,
        topic: &str,
        type_name: &'static str,
        stamp: Nanos,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let log_time = u64::try_from(stamp).map_err(|_| RecordError::Stamp {
            path: self.path.display().to_string(),
            stamp,
        })?;
        let channel = match self.channels.get(topic) {
            Some(&(id, t)) => {
                debug_assert_eq!(t, type_name, "one type per topic");
                id
            }
            None => {
                let schema = match self.schemas.get(type_name) {
                    Some(&id) => id,
                    None => {
                        let definition = msgs::definition(type_name).unwrap_or_else(|| {
                            unreachable!("every recorded type has a definition")
                        });
                        let id = self
                            .writer
                            .add_schema(type_name, "ros2msg", definition.as_bytes())
                            .map_err(|e| self.mcap_error(e))?;
                        self.schemas.insert(type_name, id);
                        id
                    }
                };
                let id = self
                    .writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(|e| self.mcap_error(e))?;
                self.channels.insert(topic.to_string(), (id, type_name));
                id
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|e| self.mcap_error(e))?;
        *self.messages.entry(topic.to_string()).or_insert(0) += 1;
        Ok(())
    }

    /// A `sensor_msgs/msg/LaserScan` on `topic`.
    pub fn scan(&mut self, topic: &str, scan: &LaserScanMsg) -> Result<(), RecordError> {
        let data = msgs::encode_laser_scan(scan);
        self.write(topic, "sensor_msgs/msg/LaserScan", scan.header.stamp, &data)
    }

    /// A `tf2_msgs/msg/TFMessage` on `topic` (`/tf` or `/tf_static`) at `stamp`.
    pub fn transforms(
        &mut self,
        topic: &str,
        stamp: Nanos,
        transforms: &[TransformStamped],
    ) -> Result<(), RecordError> {
        let data = msgs::encode_tf_message(transforms);
        self.write(topic, "tf2_msgs/msg/TFMessage", stamp, &data)
    }

    /// A `nav_msgs/msg/OccupancyGrid` on `topic`.
    pub fn grid(&mut self, topic: &str, grid: &OccupancyGridMsg) -> Result<(), RecordError> {
        let data = msgs::encode_occupancy_grid(grid);
        self.write(
            topic,
            "nav_msgs/msg/OccupancyGrid",
            grid.header.stamp,
            &data,
        )
    }

    /// A `geometry_msgs/msg/PoseArray` on `topic`.
    pub fn poses(
        &mut self,
        topic: &str,
        header: &Header,
        poses: &[Transform3],
    ) -> Result<(), RecordError> {
        let data = msgs::encode_pose_array(header, poses);
        self.write(topic, "geometry_msgs/msg/PoseArray", header.stamp, &data)
    }

    /// A `nav_msgs/msg/Path` on `topic`.
    pub fn path(
        &mut self,
        topic: &str,
        header: &Header,
        poses: &[(Nanos, Transform3)],
    ) -> Result<(), RecordError> {
        let data = msgs::encode_path(header, poses);
        self.write(topic, "nav_msgs/msg/Path", header.stamp, &data)
    }

    /// An `emslam_msgs/msg/Uncertainty` on `topic`.
    pub fn uncertainty(
        &mut self,
        topic: &str,
        m: &msgs::UncertaintyMsg,
    ) -> Result<(), RecordError> {
        let data = msgs::encode_uncertainty(m);
        self.write(topic, msgs::UNCERTAINTY_TYPE, m.header.stamp, &data)
    }

    /// Messages written so far, per topic.
    pub fn messages(&self) -> &BTreeMap<String, u64> {
        &self.messages
    }

    /// Closes the file (summary and indexes) and renames it to its destination.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        let name = self.path.display().to_string();
        self.writer.finish().map_err(|e| self.mcap_error(e))?;
        let mut inner = self.writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|source| RecordError::Io {
            path: name.clone(),
            source,
        })?;
        inner
            .get_ref()
            .sync_all()
            .map_err(|source| RecordError::Io {
                path: name.clone(),
                source,
            })?;
        drop(inner);
        self.tmp.persist(&self.path).map_err(|e| RecordError::Io {
            path: name.clone(),
            source: e.error,
        })?;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(RecordSummary {
            path: self.path,
            messages: self.messages,
            bytes,
        })
    }
}

/// A map image as a `nav_msgs/msg/OccupancyGrid`: grey level `v` becomes the
/// occupancy `round(100 · (255 − v) / 255)` percent, the unknown grey −1, and the
/// rows are flipped (an image starts at the top, a grid at its origin).
pub fn occupancy_grid(image: &MapImage, header: Header) -> OccupancyGridMsg {
    let mut lut = [0i8; 256];
    for (v, slot) in lut.iter_mut().enumerate() {
        *slot = if v == usize::from(UNKNOWN_PIXEL) {
            -1
        } else {
            ((255 - v) as f64 * 100.0 / 255.0).round() as i8
        };
    }
    let mut data = Vec::with_capacity(image.width * image.height);
    for row in image.pixels.chunks_exact(image.width.max(1)).rev() {
        data.extend(row.iter().map(|&v| lut[usize::from(v)]));
    }
    OccupancyGridMsg {
        header,
        resolution: image.resolution as f32,
        width: image.width as u32,
        height: image.height as u32,
        origin: Transform3 {
            translation: [image.origin[0], image.origin[1], 0.0],
            rotation: [0.0, 0.0, 0.0, 1.0],
        },
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_become_grids_bottom_row_first() {
        let img = MapImage {
            width: 2,
            height: 2,
            // top row: occupied, unknown; bottom row: free, half.
            pixels: vec![0, UNKNOWN_PIXEL, 254, 128],
            resolution: 0.05,
            origin: [-1.0, 2.0, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
        };
        let g = occupancy_grid(
            &img,
            Header {
                stamp: 7,
                frame_id: "map".into(),
            },
        );
        assert_eq!(g.data, vec![0, 50, 100, -1]);
        assert_eq!((g.width, g.height), (2, 2));
        assert_eq!(g.origin.translation, [-1.0, 2.0, 0.0]);
    }

    #[test]
    fn a_failed_recording_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        {
            let mut r = Recorder::create(&path).unwrap();
            r.transforms("/tf", 5, &[]).unwrap();
            assert!(r.transforms("/tf", -1, &[]).is_err());
            // Dropped without finish: the temporary file goes with it.
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let mut r = Recorder::create(&path).unwrap();
        r.transforms("/tf", 5, &[]).unwrap();
        let s = r.finish().unwrap();
        assert_eq!(s.messages["/tf"], 1);
        assert!(s.bytes > 0 && path.is_file());
    }
}

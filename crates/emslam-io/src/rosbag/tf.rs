//! A tf buffer over a whole bag: every transform of `/tf`, `/tf_static` (and of an
//! odometry topic, if one stands in for `/tf`), looked up between any two frames at
//! any stamp the data cover, as `tf2` does: each frame has one parent; a lookup
//! walks both frames up to their closest common ancestor and composes the edges on
//! the way, interpolating each time-varying edge at the stamp (translation
//! linearly, rotation by slerp). A stamp outside an edge's samples is an
//! extrapolation and fails, as in `tf2`; static edges hold at all times.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use crate::ros::geometry::Transform3;
use crate::ros::msgs::Nanos;

/// Longest chain of parents followed before the tree is called cyclic.
const MAX_DEPTH: usize = 64;

/// One parent → child edge.
#[derive(Clone, Debug, Default)]
struct Edge {
    parent: String,
    /// The latest static transform, which then holds at every time.
    fixed: Option<Transform3>,
    /// Time-varying samples, sorted by stamp after [`TfBuffer::finish`].
    samples: Vec<(Nanos, Transform3)>,
    /// Where the edge came from (`/tf`, `/tf_static`, `/odom`).
    sources: BTreeSet<String>,
}

/// Why a lookup failed.
#[derive(Clone, Debug, PartialEq)]
pub enum LookupError {
    /// A frame appears in no transform.
    UnknownFrame(String),
    /// The two frames are in different trees.
    NotConnected {
        /// Root of the target frame's tree.
        target_root: String,
        /// Root of the source frame's tree.
        source_root: String,
    },
    /// The stamp is outside an edge's samples.
    Extrapolation {
        /// The edge's parent.
        parent: String,
        /// The edge's child.
        child: String,
        /// Its first and last samples.
        first: Nanos,
        /// See `first`.
        last: Nanos,
    },
    /// Following parents never reaches a root.
    Cycle(String),
}

impl std::fmt::Display for LookupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LookupError::UnknownFrame(frame) => write!(f, "no transform mentions frame `{frame}`"),
            LookupError::NotConnected {
                target_root,
                source_root,
            } => write!(
                f,
                "the frames are in separate trees (rooted at `{target_root}` and `{source_root}`)"
            ),
            LookupError::Extrapolation {
                parent,
                child,
                first,
                last,
            } => write!(
                f,
                "`{parent}` → `{child}` is only known from {} to {} s",
                seconds(*first),
                seconds(*last)
            ),
            LookupError::Cycle(frame) => write!(f, "the parents of `{frame}` form a cycle"),
        }
    }
}

/// Nanoseconds as seconds with six decimals, for messages.
pub fn seconds(t: Nanos) -> String {
    format!("{:.6}", t as f64 * 1e-9)
}

/// Every transform of a bag, by child frame.
#[derive(Clone, Debug, Default)]
pub struct TfBuffer {
    edges: BTreeMap<String, Edge>,
    /// Children that were given more than one parent: child → parents.
    reparented: BTreeMap<String, BTreeSet<String>>,
}

impl TfBuffer {
    fn edge(&mut self, parent: &str, child: &str, source: &str) -> &mut Edge {
        let edge = self.edges.entry(child.to_string()).or_insert_with(|| Edge {
            parent: parent.to_string(),
            ..Edge::default()
        });
        if edge.parent != parent {
            // tf2 would silently switch parents; here the first one stays and the
            // conflict is reported if a lookup goes through this frame.
            self.reparented
                .entry(child.to_string())
                .or_insert_with(|| BTreeSet::from([edge.parent.clone()]))
                .insert(parent.to_string());
        }
        edge.sources.insert(source.to_string());
        edge
    }

    /// Adds a time-varying transform `parent_from_child` at `stamp`.
    pub fn insert(
        &mut self,
        parent: &str,
        child: &str,
        stamp: Nanos,
        parent_from_child: Transform3,
        source: &str,
    ) {
        let edge = self.edge(parent, child, source);
        if edge.parent == parent {
            edge.samples.push((stamp, parent_from_child));
        }
    }

    /// Adds a static transform `parent_from_child` (a later one replaces it).
    pub fn insert_static(
        &mut self,
        parent: &str,
        child: &str,
        parent_from_child: Transform3,
        source: &str,
    ) {
        let edge = self.edge(parent, child, source);
        if edge.parent == parent {
            edge.fixed = Some(parent_from_child);
        }
    }

    /// Sorts the samples (bags hold them in receive order); of several samples
    /// with one stamp, the last received wins.
    pub fn finish(&mut self) {
        for edge in self.edges.values_mut() {
            // Stable sort, then keep the last of each run of equal stamps.
            edge.samples.sort_by_key(|s| s.0);
            let mut kept: Vec<(Nanos, Transform3)> = Vec::with_capacity(edge.samples.len());
            for s in edge.samples.drain(..) {
                match kept.last_mut() {
                    Some(last) if last.0 == s.0 => *last = s,
                    _ => kept.push(s),
                }
            }
            edge.samples = kept;
        }
    }

    /// Whether `frame` appears in any transform.
    pub fn knows(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// `frame` and its ancestors, nearest first.
    fn chain<'a>(&'a self, frame: &'a str) -> Result<Vec<&'a str>, LookupError> {
        if !self.knows(frame) {
            return Err(LookupError::UnknownFrame(frame.to_string()));
        }
        let mut out = vec![frame];
        let mut current = frame;
        while let Some(edge) = self.edges.get(current) {
            if out.len() > MAX_DEPTH || out.contains(&edge.parent.as_str()) {
                return Err(LookupError::Cycle(frame.to_string()));
            }
            current = &edge.parent;
            out.push(current);
        }
        Ok(out)
    }

    /// `parent_from_child` of the edge above `child` at `stamp`.
    fn edge_at(&self, child: &str, stamp: Nanos) -> Result<Transform3, LookupError> {
        let edge = &self.edges[child];
        if let Some(fixed) = edge.fixed {
            return Ok(fixed);
        }
        let s = &edge.samples;
        let extrapolation = || LookupError::Extrapolation {
            parent: edge.parent.clone(),
            child: child.to_string(),
            first: s.first().map_or(0, |x| x.0),
            last: s.last().map_or(0, |x| x.0),
        };
        let i = s.partition_point(|x| x.0 < stamp);
        match (s.get(i), i.checked_sub(1).and_then(|j| s.get(j))) {
            (Some(&(t, exact)), _) if t == stamp => Ok(exact),
            (Some(&(t1, after)), Some(&(t0, before))) => {
                let f = (stamp - t0) as f64 / (t1 - t0) as f64;
                Ok(before.interpolate(&after, f))
            }
            _ => Err(extrapolation()),
        }
    }

    /// `root_from_frame` along `chain` up to (not including the edge above) `root`.
    fn up_to(&self, chain: &[&str], root: &str, stamp: Nanos) -> Result<Transform3, LookupError> {
        let mut root_from_frame = Transform3::IDENTITY;
        for child in chain.iter().take_while(|f| **f != root) {
            // parent_from_child, applied on the left: root_from_parent · parent_from_child
            // is built from the frame up, so compose in reverse.
            root_from_frame = self.edge_at(child, stamp)?.compose(&root_from_frame);
        }
        Ok(root_from_frame)
    }

    /// `target_from_source` at `stamp`.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp: Nanos,
    ) -> Result<Transform3, LookupError> {
        if target == source {
            return Ok(Transform3::IDENTITY);
        }
        let up_source = self.chain(source)?;
        let up_target = self.chain(target)?;
        let Some(common) = up_source.iter().find(|f| up_target.contains(f)).copied() else {
            return Err(LookupError::NotConnected {
                target_root: up_target.last().copied().unwrap_or(target).to_string(),
                source_root: up_source.last().copied().unwrap_or(source).to_string(),
            });
        };
        let common_from_source = self.up_to(&up_source, common, stamp)?;
        let common_from_target = self.up_to(&up_target, common, stamp)?;
        Ok(common_from_target.inverse().compose(&common_from_source))
    }

    /// Frames on the way from `a` to `b` that were given more than one parent.
    pub fn conflicts_between(&self, a: &str, b: &str) -> Vec<(String, Vec<String>)> {
        let mut frames: BTreeSet<&str> = BTreeSet::new();
        for f in [a, b] {
            if let Ok(c) = self.chain(f) {
                frames.extend(c);
            }
        }
        frames
            .into_iter()
            .filter_map(|f| {
                self.reparented
                    .get(f)
                    .map(|p| (f.to_string(), p.iter().cloned().collect()))
            })
            .collect()
    }

    /// One line per edge, `parent → child (static | N samples t0–t1 s) from /tf`,
    /// for error messages.
    pub fn describe(&self) -> String {
        if self.edges.is_empty() {
            return "  (no transforms at all)\n".into();
        }
        let mut s = String::new();
        for (child, e) in &self.edges {
            let kind = match (e.fixed, e.samples.first(), e.samples.last()) {
                (Some(_), _, _) => "static".to_string(),
                (None, Some(a), Some(b)) => format!(
                    "{} samples, {} to {} s",
                    e.samples.len(),
                    seconds(a.0),
                    seconds(b.0)
                ),
                _ => "no samples".to_string(),
            };
            let sources: Vec<&str> = e.sources.iter().map(String::as_str).collect();
            let _ = writeln!(
                s,
                "  {} → {child} ({kind}; from {})",
                e.parent,
                sources.join(", ")
            );
        }
        s
    }

    /// Number of edges.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether there are no transforms.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use emslam_core::Pose2;

    fn planar(x: f64, y: f64, theta: f64) -> Transform3 {
        Transform3::from_pose2(&Pose2::new(x, y, theta))
    }

    fn buffer() -> TfBuffer {
        let mut tf = TfBuffer::default();
        // map → odom (static here), odom → base_footprint (moving),
        // base_footprint → base_link → laser_mount → laser (static).
        tf.insert_static("map", "odom", planar(10.0, 0.0, 0.0), "/tf_static");
        tf.insert(
            "odom",
            "base_footprint",
            2_000,
            planar(2.0, 0.0, 1.0),
            "/tf",
        );
        tf.insert("odom", "base_footprint", 0, planar(0.0, 0.0, 0.0), "/tf");
        tf.insert_static(
            "base_footprint",
            "base_link",
            planar(0.0, 0.0, 0.0),
            "/tf_static",
        );
        tf.insert_static(
            "base_link",
            "laser_mount",
            planar(0.1, 0.0, 0.0),
            "/tf_static",
        );
        tf.insert_static("laser_mount", "laser", planar(0.12, 0.0, 0.5), "/tf_static");
        tf.finish();
        tf
    }

    #[test]
    fn chains_compose_and_moving_edges_interpolate() {
        let tf = buffer();
        let mid = tf.lookup("odom", "base_link", 1_000).unwrap().to_pose2();
        assert!(
            (mid.x - 1.0).abs() < 1e-12 && (mid.theta - 0.5).abs() < 1e-12,
            "{mid:?}"
        );
        let exact = tf.lookup("odom", "base_link", 2_000).unwrap().to_pose2();
        assert_eq!((exact.x, exact.theta), (2.0, 1.0));
        let mount = tf.lookup("base_link", "laser", 123).unwrap().to_pose2();
        assert!((mount.x - 0.22).abs() < 1e-12 && (mount.theta - 0.5).abs() < 1e-12);
        // Inverse direction, and through the common ancestor `map`.
        let inv = tf.lookup("laser", "base_link", 0).unwrap().to_pose2();
        let expected = Pose2::new(0.22, 0.0, 0.5).inverse();
        assert!((inv.x - expected.x).abs() < 1e-12 && (inv.y - expected.y).abs() < 1e-12);
        let in_map = tf.lookup("map", "laser", 0).unwrap().to_pose2();
        assert!((in_map.x - 10.22).abs() < 1e-12);
    }

    #[test]
    fn failures_say_why() {
        let tf = buffer();
        assert!(matches!(
            tf.lookup("odom", "base_link", 2_001),
            Err(LookupError::Extrapolation {
                first: 0,
                last: 2_000,
                ..
            })
        ));
        assert_eq!(
            tf.lookup("odom", "lidar", 0),
            Err(LookupError::UnknownFrame("lidar".into()))
        );
        let mut two = buffer();
        two.insert_static("world", "other", Transform3::IDENTITY, "/tf_static");
        two.finish();
        assert!(matches!(
            two.lookup("odom", "other", 0),
            Err(LookupError::NotConnected { .. })
        ));
        let mut cyclic = TfBuffer::default();
        cyclic.insert_static("a", "b", Transform3::IDENTITY, "/tf");
        cyclic.insert_static("b", "a", Transform3::IDENTITY, "/tf");
        assert!(matches!(
            cyclic.lookup("a", "c", 0),
            Err(LookupError::UnknownFrame(_))
        ));
        assert!(matches!(
            cyclic.lookup("b", "a", 0),
            Err(LookupError::Cycle(_))
        ));
        let d = tf.describe();
        assert!(d.contains("odom → base_footprint (2 samples"), "{d}");
        assert!(
            d.contains("laser_mount → laser (static; from /tf_static)"),
            "{d}"
        );
    }

    #[test]
    fn a_second_parent_is_reported_not_followed() {
        let mut tf = buffer();
        tf.insert("map", "base_footprint", 0, Transform3::IDENTITY, "/tf");
        tf.finish();
        let c = tf.conflicts_between("odom", "base_link");
        assert_eq!(
            c,
            vec![(
                "base_footprint".to_string(),
                vec!["map".into(), "odom".into()]
            )]
        );
        assert!(tf.lookup("odom", "base_link", 1_000).is_ok());
    }

    #[test]
    fn duplicate_stamps_keep_the_last_received() {
        let mut tf = TfBuffer::default();
        tf.insert("odom", "base_link", 5, planar(1.0, 0.0, 0.0), "/tf");
        tf.insert("odom", "base_link", 5, planar(2.0, 0.0, 0.0), "/tf");
        tf.finish();
        assert_eq!(
            tf.lookup("odom", "base_link", 5).unwrap().translation[0],
            2.0
        );
    }
}

//! The trajectory tree: each particle points at the newest node of its path, and
//! nodes point at their parents through `Arc`, so particles that descend from the
//! same ancestor share that ancestor's history and resampling copies no history.

use std::sync::Arc;

use emslam_core::Pose2;

/// One filter update on a particle's path.
#[derive(Debug)]
pub struct TrajectoryNode {
    /// Corrected robot pose at this update.
    pub world_from_robot: Pose2,
    /// Index of the filter update (0 = the first scan); later than the parent's
    /// (the filter's nodes always are: the path entropy's walk relies on it).
    pub update: usize,
    /// The node of the previous update, `None` at the root.
    pub parent: Option<Arc<TrajectoryNode>>,
}

impl TrajectoryNode {
    /// A new node appended after `parent`.
    pub fn child_of(
        parent: Option<Arc<TrajectoryNode>>,
        world_from_robot: Pose2,
        update: usize,
    ) -> Arc<Self> {
        debug_assert!(
            parent.as_ref().is_none_or(|p| p.update < update),
            "a node's update must be later than its parent's"
        );
        Arc::new(TrajectoryNode {
            world_from_robot,
            update,
            parent,
        })
    }

    /// The nodes from this one back to the root (newest first).
    pub fn ancestry(self: &Arc<Self>) -> impl Iterator<Item = &TrajectoryNode> + '_ {
        let mut next: Option<&TrajectoryNode> = Some(self);
        std::iter::from_fn(move || {
            let n = next?;
            next = n.parent.as_deref();
            Some(n)
        })
    }

    /// The path from the root to this node, oldest first.
    pub fn path(self: &Arc<Self>) -> Vec<(usize, Pose2)> {
        let mut v: Vec<_> = self
            .ancestry()
            .map(|n| (n.update, n.world_from_robot))
            .collect();
        v.reverse();
        v
    }
}

impl Drop for TrajectoryNode {
    // A path of a million updates would overflow the stack if dropped recursively.
    fn drop(&mut self) {
        let mut next = self.parent.take();
        while let Some(node) = next {
            match Arc::try_unwrap(node) {
                Ok(mut n) => next = n.parent.take(),
                Err(_) => break,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_history_and_paths() {
        let root = TrajectoryNode::child_of(None, Pose2::IDENTITY, 0);
        let a = TrajectoryNode::child_of(Some(root.clone()), Pose2::new(1.0, 0.0, 0.0), 1);
        let b = TrajectoryNode::child_of(Some(root.clone()), Pose2::new(0.0, 1.0, 0.0), 1);
        assert_eq!(Arc::strong_count(&root), 3);
        assert_eq!(a.path().len(), 2);
        assert_eq!(b.path()[1].1.y, 1.0);
        drop(a);
        assert_eq!(Arc::strong_count(&root), 2);
    }

    #[test]
    fn long_paths_drop_without_overflow() {
        let mut node = TrajectoryNode::child_of(None, Pose2::IDENTITY, 0);
        for i in 1..1_000_000 {
            node = TrajectoryNode::child_of(Some(node), Pose2::IDENTITY, i);
        }
        assert_eq!(node.update, 999_999);
        drop(node);
    }
}

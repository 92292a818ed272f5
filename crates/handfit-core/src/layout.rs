//! State vector layout: names, indices and blocks (DESIGN.md §3).
//!
//! `x = [pose (m), pose velocity (m), shape (n)]` with `m = 6 + 4F`, `n = 3F + 3`:
//! - pose: `tx, ty, q0, q1, q2, q3, theta_{f}_{j}` (f = 0..F−1, j = 0..3);
//! - velocity: the pose names with `_dot` appended;
//! - shape: `r_{f}_{k}` (f = 0..F−1, k = 1..3), then `palm_w, palm_h, palm_d`.

use std::ops::Range;

use crate::error::{CoreError, Result};

/// Index arithmetic for the state vector of a model with `fingers` fingers.
///
/// Cheap to copy; every index function is O(1) and allocation free.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLayout {
    fingers: usize,
}

/// What kind of quantity a state entry is; decides units and process noise group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryKind {
    /// Wrist image position `tx, ty` (px).
    Translation,
    /// Quaternion component `q0..q3` (carries rotation and scale, unitless).
    Quaternion,
    /// Joint angle `theta_f_j` (rad).
    Angle,
    /// Velocity of a pose entry (per frame).
    Velocity(PoseKind),
    /// Link length `r_f_k` (px at unit scale).
    Length,
    /// Palm size `palm_w, palm_h, palm_d` (px at unit scale).
    Palm,
}

/// The group of a pose entry (for velocities).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseKind {
    /// Translation velocity (px/frame).
    Translation,
    /// Quaternion velocity (1/frame).
    Quaternion,
    /// Joint angle velocity (rad/frame).
    Angle,
}

impl StateLayout {
    /// Layout for a model with `fingers` fingers.
    pub const fn new(fingers: usize) -> Self {
        StateLayout { fingers }
    }
    /// Number of fingers F.
    pub const fn fingers(&self) -> usize {
        self.fingers
    }
    /// Pose dimension m = 6 + 4F.
    pub const fn pose_dim(&self) -> usize {
        6 + 4 * self.fingers
    }
    /// Shape dimension n = 3F + 3.
    pub const fn shape_dim(&self) -> usize {
        3 * self.fingers + 3
    }
    /// Full state dimension 2m + n (37 for two fingers, 70 for five).
    pub const fn dim(&self) -> usize {
        2 * self.pose_dim() + self.shape_dim()
    }
    /// Index of `tx`.
    pub const fn tx(&self) -> usize {
        0
    }
    /// Index of `ty`.
    pub const fn ty(&self) -> usize {
        1
    }
    /// Index of `q{k}`, k = 0..3.
    pub const fn q(&self, k: usize) -> usize {
        2 + k
    }
    /// Index of `theta_{f}_{j}`, j = 0 (abduction) ..3.
    pub const fn theta(&self, f: usize, j: usize) -> usize {
        6 + 4 * f + j
    }
    /// Index of the velocity of pose entry `i` (`i < pose_dim()`).
    pub const fn vel(&self, i: usize) -> usize {
        self.pose_dim() + i
    }
    /// Index of `r_{f}_{k}`, k = 1..3.
    pub const fn r(&self, f: usize, k: usize) -> usize {
        2 * self.pose_dim() + 3 * f + (k - 1)
    }
    /// Index of `palm_w`.
    pub const fn palm_w(&self) -> usize {
        2 * self.pose_dim() + 3 * self.fingers
    }
    /// Index of `palm_h`.
    pub const fn palm_h(&self) -> usize {
        self.palm_w() + 1
    }
    /// Index of `palm_d`.
    pub const fn palm_d(&self) -> usize {
        self.palm_w() + 2
    }
    /// Range of the pose block.
    pub const fn pose(&self) -> Range<usize> {
        0..self.pose_dim()
    }
    /// Range of the velocity block.
    pub const fn velocity(&self) -> Range<usize> {
        self.pose_dim()..2 * self.pose_dim()
    }
    /// Range of the shape block.
    pub const fn shape(&self) -> Range<usize> {
        2 * self.pose_dim()..self.dim()
    }
    /// Range of the quaternion `q0..q3`.
    pub const fn quaternion(&self) -> Range<usize> {
        2..6
    }

    /// Name of pose entry `i < pose_dim()`.
    fn pose_name(&self, i: usize) -> String {
        match i {
            0 => "tx".into(),
            1 => "ty".into(),
            2..=5 => format!("q{}", i - 2),
            _ => {
                let k = i - 6;
                format!("theta_{}_{}", k / 4, k % 4)
            }
        }
    }

    /// Name of entry `i` (DESIGN.md §3), or `None` if out of range.
    pub fn name(&self, i: usize) -> Option<String> {
        let m = self.pose_dim();
        if i < m {
            Some(self.pose_name(i))
        } else if i < 2 * m {
            Some(format!("{}_dot", self.pose_name(i - m)))
        } else if i < self.dim() {
            let k = i - 2 * m;
            if k < 3 * self.fingers {
                Some(format!("r_{}_{}", k / 3, k % 3 + 1))
            } else {
                Some(["palm_w", "palm_h", "palm_d"][k - 3 * self.fingers].into())
            }
        } else {
            None
        }
    }

    /// All names in state order.
    pub fn names(&self) -> Vec<String> {
        (0..self.dim()).filter_map(|i| self.name(i)).collect()
    }

    /// Index of a state name, or `None` if the model has no such entry.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        let (base, dot) = match name.strip_suffix("_dot") {
            Some(b) => (b, true),
            None => (name, false),
        };
        let pose = match base {
            "tx" => Some(0),
            "ty" => Some(1),
            "q0" | "q1" | "q2" | "q3" => Some(2 + (base.as_bytes()[1] - b'0') as usize),
            _ => base.strip_prefix("theta_").and_then(|rest| {
                let (f, j) = parse_pair(rest)?;
                (f < self.fingers && j < 4).then(|| self.theta(f, j))
            }),
        };
        if let Some(p) = pose {
            return Some(if dot { self.vel(p) } else { p });
        }
        if dot {
            return None;
        }
        match base {
            "palm_w" => Some(self.palm_w()),
            "palm_h" => Some(self.palm_h()),
            "palm_d" => Some(self.palm_d()),
            _ => base.strip_prefix("r_").and_then(|rest| {
                let (f, k) = parse_pair(rest)?;
                (f < self.fingers && (1..=3).contains(&k)).then(|| self.r(f, k))
            }),
        }
    }

    /// Like [`index_of`](Self::index_of) but with a descriptive error.
    pub fn require(&self, name: &str) -> Result<usize> {
        self.index_of(name).ok_or_else(|| CoreError::UnknownName {
            name: name.to_string(),
            dim: self.dim(),
            example: format!("theta_{}_1", self.fingers.saturating_sub(1)),
        })
    }

    /// The kind of entry `i`.
    pub fn kind(&self, i: usize) -> Option<EntryKind> {
        let m = self.pose_dim();
        let pose_kind = |p: usize| match p {
            0 | 1 => PoseKind::Translation,
            2..=5 => PoseKind::Quaternion,
            _ => PoseKind::Angle,
        };
        if i < m {
            Some(match pose_kind(i) {
                PoseKind::Translation => EntryKind::Translation,
                PoseKind::Quaternion => EntryKind::Quaternion,
                PoseKind::Angle => EntryKind::Angle,
            })
        } else if i < 2 * m {
            Some(EntryKind::Velocity(pose_kind(i - m)))
        } else if i < self.palm_w() {
            Some(EntryKind::Length)
        } else if i < self.dim() {
            Some(EntryKind::Palm)
        } else {
            None
        }
    }

    /// Whether entry `i` is an angle or an angle velocity (degrees allowed in config).
    pub fn is_angular(&self, i: usize) -> bool {
        matches!(self.kind(i), Some(EntryKind::Angle | EntryKind::Velocity(PoseKind::Angle)))
    }
}

fn parse_pair(s: &str) -> Option<(usize, usize)> {
    let (a, b) = s.split_once('_')?;
    if a.is_empty() || b.is_empty() || (a.len() > 1 && a.starts_with('0')) {
        return None;
    }
    Some((a.parse().ok()?, b.parse().ok()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dimensions_match_design() {
        assert_eq!(StateLayout::new(2).dim(), 37);
        assert_eq!(StateLayout::new(5).dim(), 70);
    }

    #[test]
    fn names_round_trip_and_order() {
        for f in 1..=5 {
            let l = StateLayout::new(f);
            let names = l.names();
            assert_eq!(names.len(), l.dim());
            for (i, n) in names.iter().enumerate() {
                assert_eq!(l.index_of(n), Some(i), "{n}");
            }
            let mut sorted = names.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), names.len(), "names are unique");
        }
        let l = StateLayout::new(2);
        let names = l.names();
        assert_eq!(&names[..8], &["tx", "ty", "q0", "q1", "q2", "q3", "theta_0_0", "theta_0_1"]);
        assert_eq!(names[13], "theta_1_3");
        assert_eq!(names[14], "tx_dot");
        assert_eq!(names[27], "theta_1_3_dot");
        assert_eq!(&names[28..31], &["r_0_1", "r_0_2", "r_0_3"]);
        assert_eq!(&names[34..], &["palm_w", "palm_h", "palm_d"]);
    }

    #[test]
    fn unknown_names_are_rejected() {
        let l = StateLayout::new(2);
        for bad in ["theta_2_0", "r_0_0", "r_0_4", "palm_w_dot", "r_0_1_dot", "q4", "", "theta_0", "theta_01_1"] {
            assert_eq!(l.index_of(bad), None, "{bad}");
        }
        assert!(matches!(l.require("nope"), Err(CoreError::UnknownName { .. })));
    }

    #[test]
    fn kinds() {
        let l = StateLayout::new(2);
        assert_eq!(l.kind(0), Some(EntryKind::Translation));
        assert_eq!(l.kind(3), Some(EntryKind::Quaternion));
        assert!(l.is_angular(l.theta(1, 2)));
        assert!(l.is_angular(l.vel(l.theta(1, 2))));
        assert!(!l.is_angular(l.r(0, 1)));
        assert_eq!(l.kind(l.palm_d()), Some(EntryKind::Palm));
        assert_eq!(l.kind(l.dim()), None);
    }
}

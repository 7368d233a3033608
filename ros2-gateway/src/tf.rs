//! A short tf buffer in the plane: the transforms that `/tf` and `/tf_static` carry (each
//! child frame has one parent, as in tf2), kept for [`HISTORY_NS`], and the lookup of one frame
//! in another through their common ancestor, at a stamp (interpolated between the two
//! transforms around it) or the latest one within an age. What the gateway needs to take a
//! path planned in `map` (a localisation publishes `map -> odom`) into the odometry frame.
//!
//! Planar: a transform is (x, y, yaw); z, roll and pitch are dropped (a robot in the plane).

use std::collections::{HashMap, VecDeque};

use crate::msgs::{Path, Quaternion, TransformStamped};

/// How long dynamic transforms are kept [ns].
pub const HISTORY_NS: i128 = 10_000_000_000;
/// At most this many per frame (a publisher at 1 kHz is thinned to the newest).
pub const MAX_PER_FRAME: usize = 256;
/// At most this many frames (a flood of frame names is not kept).
pub const MAX_FRAMES: usize = 256;

/// `p_parent = R(yaw) p_child + (x, y)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tf2 {
    /// Translation x [m].
    pub x: f64,
    /// Translation y [m].
    pub y: f64,
    /// Rotation about z [rad].
    pub yaw: f64,
}

impl Tf2 {
    /// No motion.
    pub const IDENTITY: Tf2 = Tf2 { x: 0.0, y: 0.0, yaw: 0.0 };

    /// `self * other`: first `other`, then `self`.
    pub fn then(&self, other: &Tf2) -> Tf2 {
        let (s, c) = self.yaw.sin_cos();
        Tf2 { x: self.x + c * other.x - s * other.y, y: self.y + s * other.x + c * other.y, yaw: self.yaw + other.yaw }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Tf2 {
        let (s, c) = self.yaw.sin_cos();
        Tf2 { x: -(c * self.x + s * self.y), y: s * self.x - c * self.y, yaw: -self.yaw }
    }

    /// A point of the child frame in the parent's.
    pub fn point(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.yaw.sin_cos();
        (self.x + c * x - s * y, self.y + s * x + c * y)
    }

    /// How far apart two transforms are: translation [m] and rotation [rad].
    pub fn distance(&self, other: &Tf2) -> (f64, f64) {
        ((self.x - other.x).hypot(self.y - other.y), wrap(self.yaw - other.yaw).abs())
    }

    fn lerp(&self, other: &Tf2, f: f64) -> Tf2 {
        Tf2 {
            x: self.x + f * (other.x - self.x),
            y: self.y + f * (other.y - self.y),
            yaw: self.yaw + f * wrap(other.yaw - self.yaw),
        }
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    stat: bool,
    /// (stamp [ns], transform), stamps increasing.
    history: VecDeque<(i128, Tf2)>,
}

/// Why a lookup failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// The frames are not connected.
    #[error("no transform from {from:?} to {target:?}: {why}")]
    Unconnected {
        /// The frame looked up.
        from: String,
        /// The frame it is wanted in.
        target: String,
        /// What is missing.
        why: String,
    },
    /// The transforms there are do not reach the stamp.
    #[error("no transform from {from:?} to {target:?} at the path's stamp: {why}")]
    Extrapolation {
        /// The frame looked up.
        from: String,
        /// The frame it is wanted in.
        target: String,
        /// How far off.
        why: String,
    },
}

/// The buffer.
#[derive(Debug, Default)]
pub struct TfBuffer {
    edges: HashMap<String, Edge>,
    /// Transforms refused (not finite, a frame to itself, beyond [`MAX_FRAMES`]).
    pub refused: u64,
}

fn clean(f: &str) -> &str {
    f.trim_start_matches('/')
}

impl TfBuffer {
    /// Takes one transform of `/tf` (`stat` false) or `/tf_static` (true), stamped
    /// `stamp_ns` on the Unix clock.
    pub fn insert(&mut self, t: &TransformStamped, stat: bool) {
        let (parent, child) = (clean(&t.header.frame_id), clean(&t.child_frame_id));
        let q = &t.transform.rotation;
        let yaw = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
        let tf = Tf2 { x: t.transform.translation.x, y: t.transform.translation.y, yaw };
        if parent.is_empty()
            || child.is_empty()
            || parent == child
            || !(tf.x.is_finite() && tf.y.is_finite() && yaw.is_finite())
        {
            self.refused += 1;
            return;
        }
        if !self.edges.contains_key(child) && self.edges.len() >= MAX_FRAMES {
            self.refused += 1;
            return;
        }
        let stamp = t.header.stamp.sec as i128 * 1_000_000_000 + t.header.stamp.nanosec as i128;
        let e = self.edges.entry(child.to_string()).or_insert_with(|| Edge {
            parent: parent.to_string(),
            stat,
            history: VecDeque::new(),
        });
        if e.parent != parent || e.stat != stat || stat {
            // re-parented, or a static transform: the newest replaces what was
            e.parent = parent.to_string();
            e.stat = stat;
            e.history.clear();
        }
        if e.history.back().is_some_and(|(s, _)| *s > stamp) {
            // out of order: put in place
            let i = e.history.partition_point(|(s, _)| *s <= stamp);
            e.history.insert(i, (stamp, tf));
        } else {
            e.history.push_back((stamp, tf));
        }
        let newest = e.history.back().map_or(stamp, |(s, _)| *s);
        while e.history.len() > MAX_PER_FRAME || e.history.front().is_some_and(|(s, _)| newest - *s > HISTORY_NS) {
            e.history.pop_front();
        }
    }

    /// `target <- source`: the transform that takes points of `source` into `target`, at
    /// `at_ns` (Unix; `None`: the latest), accepting the latest transform of an edge no older
    /// than `max_age_ns` before `at_ns` when the stamp lies beyond it.
    pub fn lookup(&self, target: &str, source: &str, at_ns: Option<i128>, max_age_ns: i128) -> Result<Tf2, TfError> {
        let (target, source) = (clean(target), clean(source));
        if target == source {
            return Ok(Tf2::IDENTITY);
        }
        // each frame's chain to its root: (frame, root <- frame)
        let chain = |from: &str| -> Result<Vec<(String, Tf2)>, TfError> {
            let mut out = vec![(from.to_string(), Tf2::IDENTITY)];
            let mut f = from.to_string();
            let mut acc = Tf2::IDENTITY;
            for _ in 0..64 {
                let Some(e) = self.edges.get(&f) else { break };
                let tf = self.sample(e, at_ns, max_age_ns).map_err(|why| TfError::Extrapolation {
                    from: source.into(),
                    target: target.into(),
                    why: format!("{} -> {f}: {why}", e.parent),
                })?;
                acc = tf.then(&acc);
                f = e.parent.clone();
                out.push((f.clone(), acc));
            }
            Ok(out)
        };
        let (up_s, up_t) = (chain(source)?, chain(target)?);
        for (fs, s_to_fs) in &up_s {
            if let Some((_, t_to_fs)) = up_t.iter().find(|(ft, _)| ft == fs) {
                // target <- common <- source
                return Ok(t_to_fs.inverse().then(s_to_fs));
            }
        }
        let known = |f: &str| self.edges.contains_key(f) || self.edges.values().any(|e| e.parent == f);
        let why = if !known(source) {
            format!("no transform names {source:?}")
        } else if !known(target) {
            format!("no transform names {target:?}")
        } else {
            "they are in different trees".into()
        };
        Err(TfError::Unconnected { from: source.into(), target: target.into(), why })
    }

    fn sample(&self, e: &Edge, at_ns: Option<i128>, max_age_ns: i128) -> Result<Tf2, String> {
        let (Some(first), Some(last)) = (e.history.front(), e.history.back()) else {
            return Err("no transform".into());
        };
        if e.stat {
            return Ok(last.1);
        }
        let Some(at) = at_ns else { return Ok(last.1) };
        if at >= last.0 {
            if at - last.0 <= max_age_ns {
                return Ok(last.1);
            }
            return Err(format!("the newest is {:.3} s older than the stamp", (at - last.0) as f64 / 1e9));
        }
        if at < first.0 {
            return Err(format!("the oldest kept is {:.3} s newer than the stamp", (first.0 - at) as f64 / 1e9));
        }
        let i = e.history.partition_point(|(s, _)| *s <= at);
        let (a, b) = (e.history[i - 1], e.history[i]);
        let f = if b.0 > a.0 { (at - a.0) as f64 / (b.0 - a.0) as f64 } else { 0.0 };
        Ok(a.1.lerp(&b.1, f))
    }
}

/// `path` in the frame `target` through `buf`, at the path's stamp (a zero stamp: the latest),
/// and the transform used (`target <- ` the path's frame).
pub fn path_into(path: &Path, target: &str, buf: &TfBuffer, max_age_ns: i128) -> Result<(Path, Tf2), TfError> {
    let st = &path.header.stamp;
    let at = (st.sec != 0 || st.nanosec != 0).then(|| st.sec as i128 * 1_000_000_000 + st.nanosec as i128);
    let t = buf.lookup(target, &path.header.frame_id, at, max_age_ns)?;
    Ok((moved(path, target, &t), t))
}

/// `path` moved by `t` into the frame `target` (poses in another frame than the path's, and
/// orientations that are not rotations, are left for the path's checks to refuse).
pub fn moved(path: &Path, target: &str, t: &Tf2) -> Path {
    let mut out = path.clone();
    let from = clean(&path.header.frame_id).to_string();
    out.header.frame_id = target.into();
    for p in &mut out.poses {
        let f = clean(&p.header.frame_id);
        if !f.is_empty() && f != from {
            continue;
        }
        p.header.frame_id = target.into();
        let (x, y) = t.point(p.pose.position.x, p.pose.position.y);
        (p.pose.position.x, p.pose.position.y) = (x, y);
        if let Some(yaw) = p.pose.orientation.yaw() {
            p.pose.orientation = Quaternion::from_yaw(yaw + t.yaw);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Quaternion, Time, Transform, Vector3};

    fn ts(parent: &str, child: &str, sec: i32, x: f64, y: f64, yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header { stamp: Time { sec, nanosec: 0 }, frame_id: parent.into() },
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
        }
    }

    fn close(a: Tf2, b: Tf2) -> bool {
        let (d, r) = a.distance(&b);
        d < 1e-9 && r < 1e-9
    }

    #[test]
    fn a_map_path_goes_into_odom_through_the_tree_at_its_stamp() {
        let mut b = TfBuffer::default();
        b.insert(&ts("map", "odom", 100, 1.0, 0.0, 0.0), false);
        b.insert(&ts("map", "odom", 102, 1.0, 2.0, 0.2), false);
        b.insert(&ts("odom", "base_link", 101, 0.5, 0.0, 0.0), false);
        // odom <- map at 101: the inverse of map -> odom halfway
        let t = b.lookup("odom", "map", Some(101_000_000_000), 0).unwrap();
        assert!(close(t, Tf2 { x: 1.0, y: 1.0, yaw: 0.1 }.inverse()), "{t:?}");
        let (x, y) = t.point(1.0, 1.0);
        assert!(x.abs() < 1e-9 && y.abs() < 1e-9, "map's (1, 1) is odom's origin then: {x} {y}");
        // through the common root: base_link <- map
        let t = b.lookup("base_link", "map", Some(101_000_000_000), 0).unwrap();
        assert!(close(t, Tf2 { x: 0.5, y: 0.0, yaw: 0.0 }.inverse().then(&Tf2 { x: 1.0, y: 1.0, yaw: 0.1 }.inverse())));
        // the latest, and a stamp beyond it within the age
        assert!(close(b.lookup("odom", "map", None, 0).unwrap(), Tf2 { x: 1.0, y: 2.0, yaw: 0.2 }.inverse()));
        assert!(b.lookup("odom", "map", Some(102_500_000_000), 1_000_000_000).is_ok());
        assert!(matches!(
            b.lookup("odom", "map", Some(105_000_000_000), 1_000_000_000),
            Err(TfError::Extrapolation { .. })
        ));
        assert!(matches!(b.lookup("odom", "earth", None, 0), Err(TfError::Unconnected { .. })));
    }

    #[test]
    fn bad_transforms_are_refused_and_the_history_is_bounded() {
        let mut b = TfBuffer::default();
        b.insert(&ts("map", "map", 1, 0.0, 0.0, 0.0), false);
        b.insert(&ts("map", "odom", 1, f64::NAN, 0.0, 0.0), false);
        assert_eq!(b.refused, 2);
        for k in 0..1000 {
            b.insert(&ts("map", "odom", k, k as f64, 0.0, 0.0), false);
        }
        assert!(b.edges["odom"].history.len() <= 11, "{}", b.edges["odom"].history.len());
        for k in 0..(MAX_FRAMES + 10) {
            b.insert(&ts("map", &format!("f{k}"), 1, 0.0, 0.0, 0.0), true);
        }
        assert!(b.edges.len() <= MAX_FRAMES);
    }
}

//! The robot side's session and odometry frame, as the controller sees them: which session a
//! state belongs to, the trajectory time it stands at, and the transform that keeps the
//! controller's frame when the robot's odometry is reset.
//!
//! Trajectory time counts from the robot side's session start (`RobotState::session_start_ns`),
//! so that a restarted controller continues the mission where it is. A new session (the robot
//! side restarted) starts time over. Within a session a new odometry epoch (the bridge
//! reconnected, the robot's counters started afresh) carries the frame over from the last pose:
//! the robot is assumed not to have moved. This part knows nothing of the control laws.

use shared_types::config::OnReset;
use shared_types::RobotState;

/// A rigid transform of the plane: the robot's odometry frame into the controller's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Frame {
    cos: f64,
    sin: f64,
    tx: f64,
    ty: f64,
    dpsi: f64,
}

impl Frame {
    /// No transform.
    pub const IDENTITY: Frame = Frame { cos: 1.0, sin: 0.0, tx: 0.0, ty: 0.0, dpsi: 0.0 };

    /// The transform taking `new` (a pose in the new odometry frame) onto `old` (the same
    /// physical pose in the controller's frame).
    pub fn carrying(new: (f64, f64, f64), old: (f64, f64, f64)) -> Frame {
        let dpsi = old.2 - new.2;
        let (sin, cos) = dpsi.sin_cos();
        let tx = old.0 - (cos * new.0 - sin * new.1);
        let ty = old.1 - (sin * new.0 + cos * new.1);
        Frame { cos, sin, tx, ty, dpsi }
    }

    /// A point of the odometry frame in the controller's.
    pub fn point(&self, x: f64, y: f64) -> (f64, f64) {
        (self.cos * x - self.sin * y + self.tx, self.sin * x + self.cos * y + self.ty)
    }

    /// The rotation from the odometry frame into the controller's [rad].
    pub fn rotation(&self) -> f64 {
        self.dpsi
    }

    /// `s` with its pose in the controller's frame.
    pub fn apply(&self, s: &RobotState) -> RobotState {
        if *self == Frame::IDENTITY {
            return *s;
        }
        RobotState {
            x: self.cos * s.x - self.sin * s.y + self.tx,
            y: self.sin * s.x + self.cos * s.y + self.ty,
            psi: s.psi + self.dpsi,
            ..*s
        }
    }
}

/// A state placed in the session: its trajectory time and its pose in the controller's frame.
#[derive(Debug, Clone, Copy)]
pub struct Framed {
    /// Trajectory time [s], from the session start.
    pub t: f64,
    /// Time since the previous state of this session [s] (0 for its first).
    pub dt: f64,
    /// The state, its pose in the controller's frame.
    pub state: RobotState,
    /// The first state of a new session (the robot side restarted).
    pub new_session: bool,
    /// The robot's odometry was reset within the session (a new epoch): the frame was carried
    /// over.
    pub reset: bool,
    /// Send a stop for this state instead of tracking (a reset with `on_reset = "stop"`).
    pub stop: bool,
}

/// The session and frame part of the controller.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Session {
    on_reset: OnReset,
    /// The odometry epoch of the last state.
    epoch: Option<u32>,
    /// The last finite pose, in the controller's frame.
    last_pose: Option<(f64, f64, f64)>,
    frame: Frame,
    /// The session start of the last state [ns].
    start_ns: Option<u64>,
    /// Trajectory time of the previous state [s].
    prev_t: Option<f64>,
}

impl Session {
    /// No state seen yet.
    pub fn new(on_reset: OnReset) -> Self {
        Self { on_reset, epoch: None, last_pose: None, frame: Frame::IDENTITY, start_ns: None, prev_t: None }
    }

    /// Whether a first state was seen.
    pub fn started(&self) -> bool {
        self.start_ns.is_some()
    }

    /// The frame in force (odometry into the controller's).
    pub fn frame(&self) -> Frame {
        self.frame
    }

    /// Places `state`, taken at monotonic time `now_ns`, in the session.
    pub fn place(&mut self, now_ns: u64, state: &RobotState) -> Framed {
        let start = state.session_start_ns;
        let new_session = self.start_ns.is_some_and(|s| s != start);
        if new_session {
            self.prev_t = None;
            self.frame = Frame::IDENTITY;
            self.last_pose = None;
        }
        self.start_ns = Some(start);
        let t = now_ns.saturating_sub(start) as f64 * 1e-9;
        let dt = self.prev_t.map_or(0.0, |p| (t - p).max(0.0));
        self.prev_t = Some(t);

        // an odometry reset: carry the frame over from the last pose (the robot has not moved)
        let reset = !new_session && self.epoch.is_some_and(|e| e != state.epoch);
        self.epoch = Some(state.epoch);
        if reset {
            if let Some(old) = self.last_pose {
                self.frame = Frame::carrying((state.x, state.y, state.psi), old);
            }
        }
        let framed = self.frame.apply(state);
        if framed.x.is_finite() && framed.y.is_finite() && framed.psi.is_finite() {
            self.last_pose = Some((framed.x, framed.y, framed.psi));
        }
        Framed { t, dt, state: framed, new_session, reset, stop: reset && self.on_reset == OnReset::Stop }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, epoch: u32, pose: (f64, f64, f64), session_start_ns: u64) -> RobotState {
        RobotState { seq, epoch, x: pose.0, y: pose.1, psi: pose.2, session_start_ns, ..Default::default() }
    }

    #[test]
    fn time_counts_from_the_session_start_and_restarts_with_a_new_session() {
        let mut s = Session::new(OnReset::Stop);
        let a = s.place(31_000_000_000, &state(1, 1, (0.0, 0.0, 0.0), 1_000_000_000));
        assert!((a.t - 30.0).abs() < 1e-12 && a.dt == 0.0 && !a.new_session);
        let b = s.place(31_100_000_000, &state(2, 1, (0.0, 0.0, 0.0), 1_000_000_000));
        assert!((b.dt - 0.1).abs() < 1e-9);
        let c = s.place(40_000_000_000, &state(1, 7, (0.0, 0.0, 0.0), 39_000_000_000));
        assert!(c.new_session && !c.reset && (c.t - 1.0).abs() < 1e-12 && c.dt == 0.0);
    }

    #[test]
    fn a_new_epoch_carries_the_frame_over_from_the_last_pose() {
        for on_reset in [OnReset::Stop, OnReset::Continue] {
            let mut s = Session::new(on_reset);
            s.place(0, &state(1, 1, (0.5, -0.3, 1.0), 0));
            // the robot's odometry restarts at the origin: the same physical pose
            let r = s.place(100_000_000, &state(2, 2, (0.0, 0.0, 0.0), 0));
            assert!(r.reset && r.stop == (on_reset == OnReset::Stop));
            assert!((r.state.x - 0.5).abs() < 1e-12 && (r.state.y + 0.3).abs() < 1e-12);
            assert!((r.state.psi - 1.0).abs() < 1e-12);
            // a motion of 1 m ahead in the new frame is 1 m along heading 1 rad in ours
            let m = s.place(200_000_000, &state(3, 2, (1.0, 0.0, 0.0), 0));
            assert!(!m.reset && !m.stop);
            assert!((m.state.x - (0.5 + 1f64.cos())).abs() < 1e-12);
            assert!((m.state.y - (-0.3 + 1f64.sin())).abs() < 1e-12);
        }
    }

    #[test]
    fn a_non_finite_pose_is_not_carried_over() {
        let mut s = Session::new(OnReset::Continue);
        s.place(0, &state(1, 1, (0.5, 0.5, 0.0), 0));
        s.place(1, &state(2, 1, (f64::NAN, 0.0, 0.0), 0));
        let r = s.place(2, &state(3, 2, (0.0, 0.0, 0.0), 0));
        assert!((r.state.x - 0.5).abs() < 1e-12, "carried from the last finite pose");
    }
}

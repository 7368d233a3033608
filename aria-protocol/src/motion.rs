//! The firmware's motion control (ARCOS/AROS), sans-IO: what the robot's microcontroller makes
//! of the motion commands before its wheel PID loops see them.
//!
//! Each axis (translation, rotation) is in one of two modes:
//! - **velocity**: VEL / RVEL / ROTATE / VEL2 set a velocity setpoint;
//! - **position**: MOVE (translate +-mm at the SETV speed) and HEAD / DHEAD / DCHEAD (turn to a
//!   heading at the SETRV speed).
//!
//! A velocity command cancels the axis's position command and the reverse (section 2.4). The
//! position servos are the firmware's: the velocity that can still stop in the remaining
//! distance, `v = min(v_max, sqrt(2 d r), k r)` for deceleration `d` and remainder `r`; the last
//! stretch is linear with gain `k` = [`POSITION_GAIN`], so that the servo also settles without
//! ringing on a robot whose wheels lag (eq. (1) behind the firmware: damping 0.5).
//!
//! Every setpoint then goes through the trapezoidal profile: toward a faster speed at the
//! acceleration (SETA / SETRA > 0), toward a slower one at the deceleration (SETA / SETRA < 0),
//! never above the maximum (SETV / SETRV). E_STOP brings both axes to rest at the robot's top
//! deceleration (the CONFIG TOP fields), whatever the client set. The profiled velocity is what
//! the wheels follow.

use core::f64::consts::PI;

/// One axis's limits, SI units (m or rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Maximum speed (SETV / SETRV) [m/s or rad/s].
    pub vel_max: f64,
    /// Acceleration (SETA / SETRA > 0) [m/s^2 or rad/s^2].
    pub accel: f64,
    /// Deceleration (SETA / SETRA < 0) [m/s^2 or rad/s^2].
    pub decel: f64,
}

/// What an axis is asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisMode {
    /// Hold this velocity [m/s or rad/s].
    Velocity(f64),
    /// Translation: travel this much further [m] (MOVE). Rotation: hold this heading [rad], in
    /// the odometry frame, wrapped to (-pi, pi] (HEAD, DHEAD, DCHEAD).
    Position(f64),
}

/// Wraps an angle to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(2.0 * PI);
    if r > PI {
        r - 2.0 * PI
    } else {
        r
    }
}

/// The position servos' gain on their last stretch [1/s].
pub const POSITION_GAIN: f64 = 4.0;

/// A position within this of its target counts as reached [m or rad] (1 mm, 0.1 deg).
const REACHED: [f64; 2] = [1e-3, 0.1 * PI / 180.0];

/// The two axes' modes and the profiled velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    modes: [AxisMode; 2],
    limits: [AxisLimits; 2],
    /// The robot's top deceleration per axis (E_STOP).
    top_decel: [f64; 2],
    /// The profiled velocity per axis: what the wheels follow.
    profiled: [f64; 2],
}

impl Motion {
    /// At rest in velocity mode, with these limits and top decelerations.
    pub fn new(trans: AxisLimits, rot: AxisLimits, top_decel: [f64; 2]) -> Self {
        Self { modes: [AxisMode::Velocity(0.0); 2], limits: [trans, rot], top_decel, profiled: [0.0; 2] }
    }

    /// Translation (0) or rotation (1) limits.
    pub fn limits(&self, axis: usize) -> AxisLimits {
        self.limits[axis]
    }
    /// Changes an axis's limits (SETV, SETA, SETRV, SETRA).
    pub fn set_limits(&mut self, axis: usize, l: AxisLimits) {
        self.limits[axis] = l;
    }
    /// The axis's mode.
    pub fn mode(&self, axis: usize) -> AxisMode {
        self.modes[axis]
    }
    /// The profiled velocities (u [m/s], w [rad/s]).
    pub fn profiled(&self) -> (f64, f64) {
        (self.profiled[0], self.profiled[1])
    }
    /// The heading setpoint [rad, odometry frame] when the rotation is in position mode.
    pub fn heading_setpoint(&self) -> Option<f64> {
        match self.modes[1] {
            AxisMode::Position(h) => Some(h),
            AxisMode::Velocity(_) => None,
        }
    }

    /// The wheels stalled: the profile restarts from rest, so that the next command ramps from
    /// the wheels' real speed rather than from the speed they could not reach.
    pub fn stalled(&mut self) {
        self.profiled = [0.0; 2];
    }

    /// VEL: a translational velocity; cancels a MOVE.
    pub fn set_velocity(&mut self, u: f64) {
        self.modes[0] = AxisMode::Velocity(u);
    }
    /// RVEL / ROTATE: a rotational velocity; cancels a heading.
    pub fn set_rot_velocity(&mut self, w: f64) {
        self.modes[1] = AxisMode::Velocity(w);
    }
    /// MOVE: translate `d` metres (+ forward) from where the robot is; cancels a VEL.
    pub fn move_by(&mut self, d: f64) {
        self.modes[0] = AxisMode::Position(d);
    }
    /// HEAD: turn to the absolute heading `h` [rad, odometry frame]; cancels a RVEL.
    pub fn head_to(&mut self, h: f64) {
        if h.is_finite() {
            self.modes[1] = AxisMode::Position(wrap(h));
        }
    }
    /// DCHEAD: moves the heading setpoint by `dh` [rad]; from the current heading `heading`
    /// when no heading is held.
    pub fn adjust_heading(&mut self, dh: f64, heading: f64) {
        let base = self.heading_setpoint().unwrap_or(heading);
        self.head_to(base + dh);
    }
    /// STOP, CLOSE, watchdog: both axes to zero velocity (positions cancelled).
    pub fn stop(&mut self) {
        self.modes = [AxisMode::Velocity(0.0); 2];
    }

    /// Advances the profile by `dt` seconds. `heading` is the robot's heading in the odometry
    /// frame and `u_meas` its translational velocity (the MOVE servo integrates it, as the
    /// firmware counts encoder ticks). `drive` false (motors off, halted, closed) brings both
    /// axes to rest at the deceleration, `estop` at the top deceleration. Returns the profiled
    /// (u [m/s], w [rad/s]).
    pub fn step(&mut self, dt: f64, heading: f64, u_meas: f64, drive: bool, estop: bool) -> (f64, f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return self.profiled();
        }
        // a non-finite measurement (a model that blew up, a corrupt pose) never reaches the
        // servos: they hold what they had
        let heading = if heading.is_finite() { heading } else { self.heading_setpoint().unwrap_or(0.0) };
        if let AxisMode::Position(r) = &mut self.modes[0] {
            if u_meas.is_finite() {
                *r -= u_meas * dt;
            }
        }
        for axis in 0..2 {
            let l = self.limits[axis];
            let decel = if estop { self.top_decel[axis] } else { l.decel };
            let target = self.target(axis, heading, drive, estop, dt);
            self.profiled[axis] = toward(self.profiled[axis], target, l.accel, decel, dt);
        }
        self.profiled()
    }
}

impl Motion {
    /// What the axis aims for now, before the profile: its velocity setpoint clamped to the
    /// maximum, or its position servo's velocity; zero when not driving or e-stopped. `dt` is
    /// the servo period (it sets when a target counts as reached).
    pub fn target(&self, axis: usize, heading: f64, drive: bool, estop: bool, dt: f64) -> f64 {
        let l = self.limits[axis];
        if !drive || estop || !heading.is_finite() {
            return 0.0;
        }
        match self.modes[axis] {
            AxisMode::Velocity(v) => v.clamp(-l.vel_max, l.vel_max),
            AxisMode::Position(p) => {
                let remaining = if axis == 0 { p } else { wrap(p - heading) };
                let r = remaining.abs();
                if r <= REACHED[axis] && self.profiled[axis].abs() < l.decel * dt * 2.0 {
                    0.0
                } else {
                    // the speed from which the deceleration still stops at the target
                    remaining.signum() * l.vel_max.min((2.0 * l.decel * r).sqrt()).min(POSITION_GAIN * r)
                }
            }
        }
    }
}

/// One profile step from `v` toward `target`: at `accel` while speeding up, at `decel` while
/// slowing down (a reversal slows down to zero first).
fn toward(v: f64, target: f64, accel: f64, decel: f64, dt: f64) -> f64 {
    let slowing = target.abs() < v.abs() || target * v < 0.0;
    let rate = if slowing { decel } else { accel };
    let next = v + (target - v).clamp(-rate * dt, rate * dt);
    // a reversal stops at zero on the decelerating step, then speeds up
    if slowing && next * v < 0.0 {
        0.0
    } else {
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motion() -> Motion {
        let t = AxisLimits { vel_max: 0.5, accel: 0.3, decel: 0.3 };
        let r = AxisLimits { vel_max: 100f64.to_radians(), accel: 100f64.to_radians(), decel: 100f64.to_radians() };
        Motion::new(t, r, [1.0, 300f64.to_radians()])
    }

    /// Follows the profile exactly (a stiff servo); returns (distance, heading, time).
    fn run(m: &mut Motion, secs: f64, pose: &mut (f64, f64)) -> f64 {
        let dt = 0.005;
        let mut t = 0.0;
        while t < secs {
            let (u, w) = m.step(dt, pose.1, m.profiled().0, true, false);
            pose.0 += u * dt;
            pose.1 = wrap(pose.1 + w * dt);
            t += dt;
        }
        t
    }

    #[test]
    fn move_stops_at_its_distance_along_the_profile() {
        let mut m = motion();
        m.move_by(0.5);
        let mut pose = (0.0, 0.0);
        run(&mut m, 6.0, &mut pose);
        assert!((pose.0 - 0.5).abs() < 1e-3, "travelled {}", pose.0);
        assert_eq!(m.profiled(), (0.0, 0.0));
    }

    #[test]
    fn head_turns_the_short_way_and_settles() {
        let mut m = motion();
        m.head_to(-170f64.to_radians());
        let mut pose = (0.0, 150f64.to_radians());
        run(&mut m, 4.0, &mut pose);
        assert!(wrap(pose.1 - (-170f64).to_radians()).abs() < 0.2f64.to_radians(), "{}", pose.1.to_degrees());
        // 40 degrees the short way (through 180), never the 320 degrees the long way
    }

    #[test]
    fn deceleration_and_acceleration_are_apart_and_estop_uses_the_top() {
        let mut m = motion();
        m.set_limits(0, AxisLimits { vel_max: 0.5, accel: 0.3, decel: 0.1 });
        m.set_velocity(0.3);
        let mut pose = (0.0, 0.0);
        run(&mut m, 1.0 + 1e-9, &mut pose);
        assert!((m.profiled().0 - 0.3).abs() < 1e-9, "accelerates at 0.3: {}", m.profiled().0);
        m.set_velocity(0.0);
        m.step(0.1, 0.0, 0.3, true, false);
        assert!((m.profiled().0 - 0.29).abs() < 1e-9, "decelerates at 0.1: {}", m.profiled().0);
        m.step(0.1, 0.0, 0.29, true, true);
        assert!((m.profiled().0 - 0.19).abs() < 1e-9, "E_STOP decelerates at the top 1.0: {}", m.profiled().0);
    }

    #[test]
    fn a_velocity_command_cancels_a_position_one_and_the_reverse() {
        let mut m = motion();
        m.move_by(1.0);
        m.set_velocity(0.2);
        assert_eq!(m.mode(0), AxisMode::Velocity(0.2));
        m.set_rot_velocity(0.3);
        m.head_to(1.0);
        assert_eq!(m.mode(1), AxisMode::Position(1.0));
        m.adjust_heading(0.5, 0.0);
        assert_eq!(m.heading_setpoint(), Some(1.5));
    }

    #[test]
    fn a_reversal_stops_first_at_the_deceleration() {
        assert_eq!(toward(0.1, -0.5, 0.3, 1.0, 0.5), 0.0);
        assert!((toward(0.0, -0.5, 0.3, 1.0, 0.5) + 0.15).abs() < 1e-12);
    }
}

//! `cmd_vel` (`geometry_msgs/Twist`) as teleoperation, with `--allow-teleop`: each Twist
//! becomes a [`TeleopCommand`] for the controller (linear.x as u, angular.z as w; REP 103), which
//! yields to them while they keep coming. The gateway's own timeout: when `cmd_vel` has been
//! silent for the timeout, one stop goes to the robot, and nothing more until the operator
//! drives again. Behind it the controller's teleop timeout and the robot side's command
//! timeout and limits still apply. A Twist that is not finite is refused and counted.

use shared_types::TeleopCommand;

use crate::msgs::Twist;

/// The teleoperation stream's state.
#[derive(Debug, Clone)]
pub struct Teleop {
    timeout_ns: u64,
    /// The newest Twist not yet passed on, and when the last one came [ns].
    pending: Option<(f64, f64)>,
    last_at: Option<u64>,
    stopped: bool,
    seq: u64,
    /// Operator commands passed on.
    pub sent: u64,
    /// Refused (not finite).
    pub refused: u64,
}

impl Teleop {
    /// A stream that stops the robot after `timeout_ns` of silence.
    pub fn new(timeout_ns: u64) -> Teleop {
        Teleop { timeout_ns, pending: None, last_at: None, stopped: true, seq: 0, sent: 0, refused: 0 }
    }

    /// A Twist came at `now` [ns].
    pub fn take(&mut self, now: u64, t: &Twist) {
        let (u, w) = (t.linear.x, t.angular.z);
        if !(u.is_finite() && w.is_finite()) {
            self.refused += 1;
            return;
        }
        self.pending = Some((u, w));
        self.last_at = Some(now);
        self.stopped = false;
    }

    /// What to send the controller at `now`: the newest Twist, or once after the timeout a stop.
    pub fn poll(&mut self, now: u64) -> Option<TeleopCommand> {
        let (u, w) = match self.pending.take() {
            Some(v) => v,
            None if !self.stopped && self.last_at.is_some_and(|t| now.saturating_sub(t) > self.timeout_ns) => {
                self.stopped = true;
                (0.0, 0.0)
            }
            None => return None,
        };
        self.seq += 1;
        self.sent += 1;
        Some(TeleopCommand { timestamp_ns: now, seq: self.seq, u, w })
    }

    /// Whether the stream stopped (a stop was sent, or none ever came).
    pub fn stopped(&self) -> bool {
        self.stopped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Vector3;

    fn twist(u: f64, w: f64) -> Twist {
        Twist { linear: Vector3 { x: u, ..Default::default() }, angular: Vector3 { z: w, ..Default::default() } }
    }

    #[test]
    fn each_twist_goes_on_and_silence_sends_one_stop() {
        let ms = 1_000_000;
        let mut t = Teleop::new(300 * ms);
        assert_eq!(t.poll(0), None, "nothing before the operator drives");
        t.take(10 * ms, &twist(0.2, 0.3));
        let c = t.poll(15 * ms).unwrap();
        assert_eq!((c.u, c.w, c.seq), (0.2, 0.3, 1));
        assert_eq!(t.poll(200 * ms), None, "no repeat within the timeout");
        t.take(220 * ms, &twist(f64::NAN, 0.0));
        assert_eq!((t.refused, t.poll(230 * ms)), (1, None));
        let stop = t.poll(311 * ms).unwrap();
        assert_eq!((stop.u, stop.w), (0.0, 0.0));
        assert!(t.stopped());
        assert_eq!(t.poll(900 * ms), None, "one stop, then silence");
    }
}

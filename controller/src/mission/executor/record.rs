//! What the executor tells: its status, and the record the robot side keeps for a restarted
//! controller (made when it changes, taken up at the first state of the same session).

use super::*;

impl Missions {
    /// A record kept from before a restart, taken up at the first state of its session.
    pub fn restore_from(&mut self, record: Box<MissionRecord>) {
        self.restore = Some(record);
    }

    /// The status at monotonic time `now_ns`.
    pub fn status(&self, now_ns: u64) -> MissionStatus {
        let queued = self.queue.len() as u32;
        let Some(c) = &self.current else {
            let e = &self.ended;
            let (fraction, left) =
                if e.state == MissionState::Succeeded as u32 { (1.0, 0.0) } else { (f64::NAN, f64::NAN) };
            return MissionStatus {
                timestamp_ns: now_ns,
                mission_id: e.id,
                state: if e.id == 0 { MissionState::Idle as u32 } else { e.state },
                kind: e.kind,
                queued,
                fraction,
                dist_error_m: e.last,
                mean_dist_error_m: e.mean,
                time_left_s: left,
                elapsed_s: f64::NAN,
                goal_dist_m: e.goal.0,
                goal_heading_rad: e.goal.1,
                goal_tolerance_m: self.cfg.goal_tolerance_m,
                heading_tolerance_rad: self.cfg.heading_tolerance_rad,
                name: e.name,
                reason: e.reason,
                ..Default::default()
            };
        };
        let tau = c.time.at(self.last_t).tau;
        let (fraction, left) = match c.reference.duration() {
            Some(d) if d > 0.0 => ((tau / d).clamp(0.0, 1.0), (d - tau).max(0.0)),
            Some(_) => (1.0, 0.0),
            None => (f64::NAN, f64::INFINITY),
        };
        let reason = match (&c.stopping, &c.blocked) {
            (Some((_, r)), _) => Text::new(r),
            (None, Some(b)) => b.why,
            (None, None) => Text::default(),
        };
        MissionStatus {
            timestamp_ns: now_ns,
            mission_id: c.id,
            state: c.state as u32,
            kind: c.kind as u32,
            queued,
            fraction,
            dist_error_m: c.err_now,
            mean_dist_error_m: c.err_sum / c.err_n.max(1) as f64,
            time_left_s: left,
            elapsed_s: tau,
            goal_dist_m: c.goal.0,
            goal_heading_rad: c.goal.1,
            goal_tolerance_m: self.cfg.goal_tolerance_m,
            heading_tolerance_rad: self.cfg.heading_tolerance_rad,
            name: Text::new(&c.spec.name),
            reason,
            updates: c.updates,
        }
    }

    /// The record for the robot side to keep, when the mission in force changed.
    pub fn take_record(&mut self, now_ns: u64, session_start_ns: u64) -> Option<Box<MissionRecord>> {
        if !std::mem::take(&mut self.record_due) {
            return None;
        }
        let mut r = Box::<MissionRecord>::default();
        r.timestamp_ns = now_ns;
        r.session_start_ns = session_start_ns;
        r.next_id = self.next_id;
        match &self.current {
            Some(c) if !c.scenario && c.stopping.is_none() => {
                r.mission_id = c.id;
                r.state = c.state as u32;
                r.anchor = [c.start.axle.x, c.start.axle.y, c.start.psi];
                r.timing = c.time.to_array(0.0);
                let n = c.bytes.len().min(MISSION_BYTES);
                r.bytes[..n].copy_from_slice(&c.bytes[..n]);
                r.len = n as u32;
            }
            // the scenario's mission: a restarted controller takes it up by default
            Some(c) if c.scenario => r.mission_id = SCENARIO_ID,
            // none, or one ending: a restarted controller holds still
            _ => r.state = MissionState::Idle as u32,
        }
        Some(r)
    }

    /// Takes up a kept record of this session.
    pub(super) fn take_record_up(&mut self, rec: &MissionRecord) {
        self.next_id = self.next_id.max(rec.next_id);
        if rec.mission_id == SCENARIO_ID {
            return;
        }
        let state = MissionState::from_code(rec.state);
        let restored = (|| {
            if !matches!(state, MissionState::Active | MissionState::Paused | MissionState::Blocked) {
                return None;
            }
            let spec = MissionSpec::decode(&rec.bytes[..(rec.len as usize).min(MISSION_BYTES)]).ok()?;
            let (time, _) = TimeMap::from_array(&rec.timing)?;
            if !rec.anchor.iter().all(|v| v.is_finite()) {
                return None;
            }
            let frame = crate::session::Frame::IDENTITY;
            let start = Start { axle: Vec2::new(rec.anchor[0], rec.anchor[1]), psi: rec.anchor[2], a: self.a, frame };
            let reference = match spec.continue_from {
                // a path that took over from a motion: rebuilt from where it did
                Some(f) => {
                    let at =
                        crate::RefPoint { pos: Vec2::new(f[0], f[1]), vel: Vec2::new(f[2], f[3]), acc: Vec2::zeros() };
                    MissionReference::continuing(&spec, &at, &start, &self.limits, &self.cfg).ok()?
                }
                None => MissionReference::build(&spec, &start, &self.limits, &self.cfg).ok()?,
            };
            let bytes = rec.bytes[..(rec.len as usize).min(MISSION_BYTES)].to_vec();
            Some(Current::new(rec.mission_id, Some((spec, bytes)), reference, time, start, state))
        })();
        self.current = restored;
        self.restart = true;
    }
}

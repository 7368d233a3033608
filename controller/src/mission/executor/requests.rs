//! The requests that change the missions: send, pause, resume, cancel, each answered at once.

use super::*;

impl Missions {
    /// Handles one request; the reply says whether it was taken and why not.
    pub fn request(&mut self, req: &MissionRequest) -> MissionReply {
        let (id, t) = (req.request_id, self.last_t);
        let state = |m: &Missions| m.current.as_ref().map_or(MissionState::Idle, |c| c.state);
        match req.op {
            op::SEND => self.send(req),
            op::UPDATE => self.update(req),
            op::PAUSE | op::RESUME | op::CANCEL => {
                let Some(c) = &self.current else {
                    if req.op == op::CANCEL && !self.queue.is_empty() {
                        self.queue.clear();
                        return reply(id, 0, true, MissionState::Idle, "cancelled the queued missions");
                    }
                    return reply(id, 0, false, MissionState::Idle, "no mission is in force");
                };
                if c.stopping.is_some() {
                    return reply(id, c.id, false, c.state, "the mission is already coming to rest to end");
                }
                let slope = self.slope(c);
                let c = self.current.as_mut().expect("checked");
                match (req.op, c.state) {
                    (op::PAUSE, MissionState::Active) => {
                        c.time.ramp_to(t, 0.0, slope);
                        c.state = MissionState::Paused;
                    }
                    (op::RESUME, MissionState::Paused) => {
                        c.time.ramp_to(t, 1.0, slope);
                        c.state = MissionState::Active;
                    }
                    (op::CANCEL, _) => {
                        c.time.ramp_to(t, 0.0, slope);
                        c.stopping = Some((MissionState::Cancelled, "cancelled on request".into()));
                        if req.mission_bytes().first() == Some(&1) {
                            self.queue.clear();
                        }
                    }
                    (_, s) => {
                        let why = if req.op == op::PAUSE { "it is not active" } else { "it is not paused" };
                        return reply(id, c.id, false, s, &format!("mission {} is {}: {why}", c.id, s.name()));
                    }
                }
                self.record_due = true;
                let c = self.current.as_ref().expect("checked");
                let note = if c.stopping.is_some() { "coming to rest along the limits" } else { "" };
                reply(id, c.id, true, c.state, note)
            }
            op::STATUS => {
                let mid = self.current.as_ref().map_or(self.ended.id, |c| c.id);
                reply(id, mid, true, state(self), "")
            }
            other => reply(id, 0, false, state(self), &format!("unknown operation {other}")),
        }
    }

    /// A new path for the mission in force: taken over from the reference's motion now, the
    /// mission keeping its id (its error statistics go on; its goal, stall and settle clocks
    /// start afresh); or, where that needs a stop, sent as a preempting mission.
    fn update(&mut self, req: &MissionRequest) -> MissionReply {
        let id = req.request_id;
        let spec = match MissionSpec::decode(req.mission_bytes()) {
            Ok(s) => s,
            Err(e) => return reply(id, 0, false, MissionState::Idle, &format!("refused: {e}")),
        };
        let why = match (&self.current, self.last_start) {
            (_, None) => "no state from the robot yet".to_string(),
            (None, _) => "no mission is in force".into(),
            (Some(c), _) if c.scenario => "the scenario's trajectory is in force".into(),
            (Some(c), _) if c.stopping.is_some() || c.state != MissionState::Active => {
                format!(
                    "the mission in force is {}",
                    if c.stopping.is_some() { "coming to rest" } else { c.state.name() }
                )
            }
            (Some(c), Some(start)) => {
                let at = MissionView { reference: &c.reference, time: c.time }.sample(self.last_t);
                // kept with where it took over, so that a restarted controller rebuilds it
                let kept =
                    MissionSpec { continue_from: Some([at.pos.x, at.pos.y, at.vel.x, at.vel.y]), ..spec.clone() };
                let bytes = MissionRequest::send(id, &kept).map(|r| r.mission_bytes().to_vec());
                match (MissionReference::continuing(&spec, &at, &start, &self.limits, &self.cfg), bytes) {
                    (Err(why), _) => why,
                    (_, Err(e)) => e.to_string(),
                    (Ok(reference), Ok(bytes)) => {
                        let t = self.last_t;
                        let c = self.current.as_mut().expect("checked");
                        c.reference = reference;
                        c.time = TimeMap::running_from(t);
                        c.kind = kept.kind();
                        c.bytes = bytes;
                        c.spec = kept;
                        c.start = start;
                        c.updates += 1;
                        (c.high_since, c.stall_since, c.end_since, c.goal) = (None, None, None, (f64::NAN, f64::NAN));
                        self.record_due = true;
                        let n = c.updates;
                        return reply(
                            id,
                            c.id,
                            true,
                            MissionState::Active,
                            &format!("update {n}: the motion goes on along the new path"),
                        );
                    }
                }
            }
        };
        let moving = self.current.as_ref().is_some_and(|c| c.stopping.is_none());
        let mut r = self.send(req);
        if r.accepted != 0 && moving {
            r.reason = Text::new(&format!("a stop first ({why}): starts when the robot has come to rest"));
        }
        r
    }

    fn send(&mut self, req: &MissionRequest) -> MissionReply {
        let id = req.request_id;
        let spec = match MissionSpec::decode(req.mission_bytes()) {
            Ok(s) => s,
            Err(e) => return reply(id, 0, false, MissionState::Idle, &format!("refused: {e}")),
        };
        let Some(start) = self.last_start else {
            return reply(id, 0, false, MissionState::Idle, "refused: no state from the robot yet");
        };
        // refused now if the robot could not follow it from where it is
        if let Err(why) = MissionReference::build(&spec, &start, &self.limits, &self.cfg) {
            return reply(id, 0, false, MissionState::Idle, &format!("refused: {why}"));
        }
        if self.queue.len() >= self.cfg.queue_max as usize {
            return reply(
                id,
                0,
                false,
                MissionState::Idle,
                &format!("refused: {} missions are queued already", self.queue.len()),
            );
        }
        let mid = self.next_id;
        self.next_id += 1;
        let pending = Pending { id: mid, bytes: req.mission_bytes().to_vec(), spec };
        let queue = pending.spec.queue;
        if queue {
            self.queue.push_back(pending);
        } else {
            // a preempting mission replaces the one in force and any earlier preempting one
            // still waiting for the robot to come to rest: those are dropped, not run later
            self.queue.retain(|p| p.spec.queue);
            self.queue.push_front(pending);
            let t = self.last_t;
            if let Some(c) = &self.current {
                let slope = self.slope(c);
                let c = self.current.as_mut().expect("checked");
                match &mut c.stopping {
                    None => {
                        c.time.ramp_to(t, 0.0, slope);
                        c.stopping = Some((MissionState::Cancelled, format!("preempted by mission {mid}")));
                    }
                    Some((MissionState::Cancelled, why)) if why.starts_with("preempted by") => {
                        *why = format!("preempted by mission {mid}");
                    }
                    Some(_) => {}
                }
            }
        }
        self.record_due = true;
        reply(
            id,
            mid,
            true,
            MissionState::Queued,
            if queue { "queued" } else { "starts when the robot has come to rest" },
        )
    }
}

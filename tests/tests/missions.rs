//! Missions in process: the controller and the simulated robot in lock-step (deterministic), a
//! mission sent mid-run, paused and resumed, cancelled, refused, queued, flooded, and taken up
//! by a restarted controller from the record the robot side keeps.

use std::path::Path;

use controller::Controller;
use plant_sim::Plant;
use shared_types::config::{ParamSource, Scenario, TrajectoryConfig};
use shared_types::mission::{
    op, MissionReply, MissionRequest, MissionSpec, MissionState, MissionStatus, PathSpec, TimedSpec, MISSION_BYTES,
};
use shared_types::VelocityCommand;

const PERIOD_NS: u64 = 100_000_000;

/// One sample of the closed loop.
#[derive(Debug, Clone, Copy)]
struct Row {
    h: [f64; 2],
    h_d: [f64; 2],
    psi: f64,
    u: f64,
    w: f64,
    cmd: VelocityCommand,
    status: MissionStatus,
}

struct Sim {
    ctl: Controller,
    plant: Plant,
    k: u64,
    rows: Vec<Row>,
    limits: shared_types::config::Limits,
}

/// The built-in scenario; `exact`: the controller knows the robot (no adaptation), so the
/// tracking says what the mission machinery does, not what the estimate does.
fn scenario(exact: bool) -> Scenario {
    let mut s = Scenario::default();
    if exact {
        s.controller.initial_estimate = ParamSource::preset("p3dx-laser");
        s.controller.adaptation.enabled = false;
        s.controller.kinematic = shared_types::config::KinematicGains { kx: 1.0, ky: 1.0, lx: 0.3, ly: 0.3 };
    }
    s
}

impl Sim {
    fn new(s: &Scenario, idle: bool) -> Sim {
        let ctl = Controller::new(&s.controller, &s.trajectory, Path::new(".")).unwrap();
        let ctl = if idle { ctl.without_mission() } else { ctl };
        let plant = Plant::new(&s.plant, s.controller.a).unwrap();
        Sim { ctl, plant, k: 0, rows: vec![], limits: s.plant.limits }
    }

    fn step(&mut self) {
        let now = self.k * PERIOD_NS;
        let st = self.plant.measure(now);
        let cmd = self.ctl.step(now, &st);
        let tel = *self.ctl.telemetry();
        let s = self.plant.true_state();
        self.rows.push(Row {
            h: tel.h,
            h_d: tel.h_d,
            psi: s[2],
            u: s[3],
            w: s[4],
            cmd,
            status: self.ctl.mission_status(now),
        });
        self.plant.step(0.1, &cmd);
        self.k += 1;
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds * 10.0).round() as u64 {
            self.step();
        }
    }

    /// Steps until the mission in force ends (at most `limit_s`); its last status.
    fn until_over(&mut self, id: u64, limit_s: f64) -> MissionStatus {
        for _ in 0..(limit_s * 10.0) as u64 {
            self.step();
            let st = self.rows.last().unwrap().status;
            if st.mission_id == id && MissionState::from_code(st.state).is_terminal() {
                return st;
            }
        }
        panic!("mission {id} did not end within {limit_s} s: {:?}", self.rows.last().unwrap().status);
    }

    fn send(&mut self, spec: &MissionSpec) -> MissionReply {
        self.ctl.handle_request(&MissionRequest::send(7, spec).unwrap())
    }

    fn ask(&mut self, what: u32) -> MissionReply {
        self.ctl.handle_request(&MissionRequest::simple(8, what))
    }

    fn status(&self) -> MissionStatus {
        self.rows.last().map(|r| r.status).unwrap_or_default()
    }
}

fn square() -> MissionSpec {
    MissionSpec {
        name: "square".into(),
        path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![1.0, 1.0], vec![0.0, 1.0], vec![0.0, 0.0]] }),
        ..Default::default()
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The commands stay within the limits, and their changes within what the wheels can follow.
fn within_limits(rows: &[Row], lim: &shared_types::config::Limits) {
    for r in rows {
        assert!(r.cmd.u_ref.abs() <= lim.u_max && r.cmd.w_ref.abs() <= lim.w_max, "{r:?}");
        assert!(r.u.abs() <= lim.u_max + 1e-9 && r.w.abs() <= lim.w_max + 1e-9, "{r:?}");
    }
}

#[test]
fn a_square_sent_mid_run_preempts_the_eight_and_is_followed_within_the_limits() {
    let mut sim = Sim::new(&scenario(true), false);
    sim.run(20.0);
    assert_eq!(sim.status().mission_id, 1, "the scenario's eight is the default mission");
    let r = sim.send(&square());
    assert_eq!((r.accepted, MissionState::from_code(r.state)), (1, MissionState::Queued), "{r:?}");
    let before = sim.rows.len();
    let end = sim.until_over(r.mission_id, 120.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
    let rows = &sim.rows[before..];
    // the eight was brought to rest first (preempted), then the square started where h was
    let first = rows.iter().position(|x| x.status.mission_id == r.mission_id).unwrap();
    assert!(rows[..first].iter().any(|x| x.status.reason.as_str().contains("preempted")));
    let start = &rows[first];
    assert!(start.u.abs() < 0.02, "the robot had come to rest: u = {}", start.u);
    assert!(dist(start.h, start.h_d) < 0.05, "no jump at the start: {start:?}");
    within_limits(rows, &sim.limits);
    let on_square: Vec<f64> = rows[first..].iter().map(|x| dist(x.h, x.h_d)).collect();
    let max = on_square.iter().cloned().fold(0.0, f64::max);
    let mean = on_square.iter().sum::<f64>() / on_square.len() as f64;
    eprintln!("square: max distance error {max:.4} m, mean {mean:.4} m, mission mean {:.4} m", end.mean_dist_error_m);
    assert!(max < 0.08 && mean < 0.03, "max {max}, mean {mean}");
    // the corners, relative to where h was and the way the robot faced when the square began:
    // the reference passes each, and the robot's h passes near
    let (o, (s0, c0)) = (start.h, start.psi.sin_cos());
    for c in [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]] {
        let corner = [o[0] + c0 * c[0] - s0 * c[1], o[1] + s0 * c[0] + c0 * c[1]];
        let reference = rows[first..].iter().map(|x| dist(x.h_d, corner)).fold(f64::INFINITY, f64::min);
        let robot = rows[first..].iter().map(|x| dist(x.h, corner)).fold(f64::INFINITY, f64::min);
        assert!(reference < 0.05 && robot < 0.08, "corner {c:?}: reference {reference:.3} m, robot {robot:.3} m");
    }
}

#[test]
fn pause_holds_the_robot_and_resume_continues_exactly_where_it_left_off() {
    let s = scenario(true);
    // the uninterrupted run
    let mut plain = Sim::new(&s, true);
    plain.run(1.0);
    let id = plain.send(&square()).mission_id;
    let plain_end = plain.until_over(id, 120.0);
    // the same with a 10 s pause 8 s in
    let mut paused = Sim::new(&s, true);
    paused.run(1.0);
    let id2 = paused.send(&square()).mission_id;
    paused.run(8.0);
    let r = paused.ask(op::PAUSE);
    assert_eq!((r.accepted, MissionState::from_code(r.state)), (1, MissionState::Paused), "{r:?}");
    let from = paused.rows.len();
    paused.run(10.0);
    // at rest within 4.3 s (0.45 m/s at accel_fraction 0.35 of du_max), then held
    let hold = &paused.rows[from + 50..];
    let frozen = hold[0].h_d;
    for x in hold {
        assert_eq!(x.h_d, frozen, "the reference is frozen while paused");
        assert!(x.u.abs() < 1e-3 && x.w.abs() < 1e-2, "the robot holds still: {x:?}");
    }
    within_limits(&paused.rows[from..], &paused.limits);
    let elapsed = paused.status().elapsed_s;
    assert_eq!(paused.ask(op::RESUME).accepted, 1);
    let end = paused.until_over(id2, 120.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
    // after the resume the reference goes on from where it froze, without a jump
    let resumed = &paused.rows[from + 100..];
    for w in resumed.windows(2) {
        assert!(dist(w[0].h_d, w[1].h_d) < 0.1 * 0.5, "a jump in the reference: {w:?}");
    }
    assert!(resumed[0].status.elapsed_s >= elapsed - 1e-9);
    // both runs end at the same goal, with the same tracking
    let goal = |sim: &Sim| sim.rows.last().unwrap().h_d;
    assert!(dist(goal(&plain), goal(&paused)) < 1e-9, "{:?} vs {:?}", goal(&plain), goal(&paused));
    eprintln!("mean error: uninterrupted {:.4} m, paused {:.4} m", plain_end.mean_dist_error_m, end.mean_dist_error_m);
    assert!(end.mean_dist_error_m < plain_end.mean_dist_error_m * 1.5 + 0.005);
}

#[test]
fn cancel_brings_the_robot_to_rest_along_the_decelerations() {
    let s = scenario(true);
    let mut sim = Sim::new(&s, true);
    sim.run(1.0);
    let long = MissionSpec { path: Some(PathSpec { waypoints: vec![vec![8.0, 0.0]] }), ..Default::default() };
    let id = sim.send(&long).mission_id;
    sim.run(6.0);
    let v0 = sim.rows.last().unwrap().u;
    assert!(v0 > 0.3, "cruising: {v0}");
    assert_eq!(sim.ask(op::CANCEL).accepted, 1);
    let from = sim.rows.len();
    let end = sim.until_over(id, 30.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Cancelled, "{end:?}");
    sim.run(3.0);
    let rows = &sim.rows[from..];
    let dec = s.controller.mission.accel_fraction * s.plant.limits.du_max;
    let t_stop = rows.iter().position(|r| r.u.abs() < 0.01).map(|i| i as f64 * 0.1).expect("comes to rest");
    eprintln!("cancel at {v0:.3} m/s: at rest after {t_stop:.1} s (the ramp alone: {:.1} s)", v0 / dec);
    assert!(t_stop <= v0 / dec + 3.0, "{t_stop} s");
    for w in rows.windows(2) {
        assert!((w[1].u - w[0].u).abs() <= s.plant.limits.du_max * 0.1 + 1e-9, "{w:?}");
    }
    assert_eq!(MissionState::from_code(sim.status().state), MissionState::Cancelled);
    assert!(sim.rows.last().unwrap().cmd.u_ref == 0.0, "no mission: zero commands");
}

#[test]
fn infeasible_missions_are_refused_and_change_nothing() {
    let s = scenario(false);
    let mut plain = Sim::new(&s, false);
    plain.run(30.0);
    let mut sim = Sim::new(&s, false);
    sim.run(10.0);
    // a CSV that demands 3 m/s
    let fast =
        MissionSpec { timed: Some(TimedSpec { points: vec![[0.0, 0.0, 0.0], [1.0, 3.0, 0.0]] }), ..Default::default() };
    let far = MissionSpec {
        path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![500.0, 0.0]] }),
        ..Default::default()
    };
    let close = MissionSpec {
        path: Some(PathSpec { waypoints: vec![vec![1.0, 0.0], vec![0.95, 0.05]] }),
        ..Default::default()
    };
    for (spec, needle) in [(&fast, "3.00 m/s"), (&far, "max_radius_m"), (&close, "segment 2")] {
        let r = sim.send(spec);
        assert_eq!(r.accepted, 0, "{spec:?}");
        assert!(r.reason.as_str().contains(needle), "{}", r.reason.as_str());
        if needle == "3.00 m/s" {
            assert!(r.reason.as_str().contains("between rows 1 and 2"), "the segment is named: {}", r.reason.as_str());
        }
    }
    // raw bytes that are not a mission, a NaN, an unknown operation
    let mut garbage = MissionRequest::simple(1, op::SEND);
    garbage.len = 100;
    garbage.bytes[..100].fill(0xAB);
    assert_eq!(sim.ctl.handle_request(&garbage).accepted, 0);
    let mut nan = square();
    nan.path.as_mut().unwrap().waypoints[1][1] = f64::NAN;
    let mut req = MissionRequest::simple(2, op::SEND);
    req.len = postcard::to_slice(&nan, &mut req.bytes[..]).unwrap().len() as u32;
    let r = sim.ctl.handle_request(&req);
    assert!(r.accepted == 0 && r.reason.as_str().contains("path.waypoints[1][1]"), "{}", r.reason.as_str());
    req.len = u32::MAX;
    assert_eq!(sim.ctl.handle_request(&req).accepted, 0);
    assert_eq!(sim.ask(99).accepted, 0);
    assert_eq!(MISSION_BYTES, req.mission_bytes().len());
    sim.run(20.0);
    // the eight went on as if nothing had been asked: the same commands, bit for bit
    for (a, b) in plain.rows.iter().zip(&sim.rows) {
        assert_eq!((a.cmd.u_ref.to_bits(), a.cmd.w_ref.to_bits()), (b.cmd.u_ref.to_bits(), b.cmd.w_ref.to_bits()));
    }
}

#[test]
fn queued_missions_run_in_order_and_a_flood_is_bounded() {
    let s = scenario(true);
    let mut sim = Sim::new(&s, true);
    sim.run(1.0);
    let a = sim.send(&square()).mission_id;
    sim.step();
    let back =
        MissionSpec { queue: true, path: Some(PathSpec { waypoints: vec![vec![0.5, 0.0]] }), ..Default::default() };
    let b = sim.send(&back).mission_id;
    assert_eq!(sim.ctl.mission_status(0).queued, 1);
    assert_eq!(MissionState::from_code(sim.until_over(a, 120.0).state), MissionState::Succeeded);
    assert_eq!(MissionState::from_code(sim.until_over(b, 60.0).state), MissionState::Succeeded);
    // a flood: the queue takes queue_max, the rest is refused, nothing grows
    let max = s.controller.mission.queue_max as usize;
    let mut queued = MissionSpec { queue: true, ..square() };
    queued.name = "flood".into();
    let taken = (0..1000).filter(|_| sim.send(&queued).accepted == 1).count();
    assert_eq!(taken, max, "the queue holds {max}");
    assert_eq!(sim.ctl.mission_status(0).queued as usize, max);
    sim.step();
    assert_eq!(sim.ctl.mission_status(0).queued as usize, max - 1, "one started");
    let r = sim.ctl.handle_request(&{
        let mut r = MissionRequest::simple(3, op::CANCEL);
        (r.len, r.bytes[0]) = (1, 1);
        r
    });
    assert_eq!(r.accepted, 1);
    sim.run(15.0);
    assert_eq!(sim.ctl.mission_status(0).queued, 0);
    assert_eq!(MissionState::from_code(sim.status().state), MissionState::Cancelled);
}

/// A replanning planner (Nav2's, about once a second): each new path starts near the robot and
/// heads to the same goal; sent as updates, they continue the motion: the mission keeps its id
/// and counts them, the robot never comes to rest before the goal, the reference never jumps,
/// and a restarted controller takes the updated mission up where it was. A path behind the
/// robot gets a stop (a new mission, preempting).
#[test]
fn replanned_paths_continue_the_motion_without_a_stop() {
    let s = scenario(true);
    let mut sim = Sim::new(&s, true);
    sim.run(1.0);
    let goal = [6.0, 1.0];
    let first = MissionSpec {
        path: Some(PathSpec { waypoints: vec![vec![3.0, 0.0], vec![6.0, 0.0], goal.to_vec()] }),
        ..Default::default()
    };
    let id = sim.send(&first).mission_id;
    sim.run(4.0);
    let from = sim.rows.len();
    let mut updates = 0;
    for k in 0..8 {
        // a new plan from just ahead of the robot's h to the goal, bending a little differently
        let h = sim.rows.last().unwrap().h;
        let mid = [(h[0] + 6.0) / 2.0, 0.05 * (k % 3) as f64];
        let waypoints = vec![vec![h[0] + 0.4, h[1]], mid.to_vec(), vec![6.0, 0.0], goal.to_vec()];
        let spec = MissionSpec { path: Some(PathSpec { waypoints }), ..Default::default() };
        let r = sim.ctl.handle_request(
            &MissionRequest::send(10 + k, &spec)
                .map(|mut q| {
                    q.op = op::UPDATE;
                    q
                })
                .unwrap(),
        );
        assert_eq!((r.accepted, r.mission_id), (1, id), "update {k}: {r:?}");
        assert!(r.reason.as_str().contains("goes on along the new path"), "{r:?}");
        updates += 1;
        sim.run(1.0);
    }
    let st = sim.status();
    assert_eq!((st.mission_id, st.updates), (id, updates), "{st:?}");
    let to = sim.rows.len();
    let slowest = sim.rows[from..to].iter().map(|r| r.u).fold(f64::INFINITY, f64::min);
    let jump = sim.rows[from..to].windows(2).map(|w| dist(w[0].h_d, w[1].h_d)).fold(0.0, f64::max);
    let du = sim.rows[from..to].windows(2).map(|w| (w[1].cmd.u_ref - w[0].cmd.u_ref).abs()).fold(0.0, f64::max);
    eprintln!(
        "{updates} updates: slowest u {slowest:.3} m/s, largest h_d step {jump:.4} m, largest u_ref step {du:.4} m/s"
    );
    assert!(slowest > 0.05, "the robot came to rest between the updates: u = {slowest}");
    assert!(jump < 0.1 * s.plant.limits.u_max + 1e-3, "the reference jumped {jump} m in a period");
    within_limits(&sim.rows[from..], &sim.limits);
    // the robot side keeps the updated mission: a restarted controller rebuilds it exactly
    let record = (0..3).filter_map(|k| sim.ctl.take_mission_record(k)).last().expect("a record");
    let before = sim.status();
    let mut restarted =
        Controller::new(&s.controller, &TrajectoryConfig::default(), Path::new(".")).unwrap().without_mission();
    restarted.restore_mission(record);
    sim.ctl = restarted;
    sim.step();
    let after = sim.status();
    assert_eq!((after.mission_id, MissionState::from_code(after.state)), (id, MissionState::Active), "{after:?}");
    assert!((after.time_left_s - (before.time_left_s - 0.1)).abs() < 0.15, "{before:?} -> {after:?}");
    let end = sim.until_over(id, 60.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
    eprintln!("the mission's mean distance error over the run: {:.4} m", end.mean_dist_error_m);
    // a robot moving straight ahead given a path behind it: a stop first, as a new mission
    let mut sim = Sim::new(&s, true);
    sim.run(1.0);
    let ahead = MissionSpec { path: Some(PathSpec { waypoints: vec![vec![3.0, 0.0]] }), ..Default::default() };
    let id2 = sim.send(&ahead).mission_id;
    sim.run(3.0);
    let h = sim.rows.last().unwrap().h;
    let back = MissionSpec { path: Some(PathSpec { waypoints: vec![vec![h[0] - 1.5, h[1]]] }), ..Default::default() };
    let mut q = MissionRequest::send(30, &back).unwrap();
    q.op = op::UPDATE;
    let r = sim.ctl.handle_request(&q);
    assert!(r.accepted == 1 && r.mission_id != id2, "{r:?}");
    assert!(r.reason.as_str().contains("a stop first"), "{r:?}");
}

#[test]
fn a_restarted_controller_takes_the_mission_up_from_the_kept_record() {
    let s = scenario(true);
    let mut sim = Sim::new(&s, true);
    sim.run(1.0);
    let id = sim.send(&square()).mission_id;
    sim.run(12.0);
    let mut record = None;
    // what the robot side keeps: the newest record the controller handed it
    for k in 0..3 {
        if let Some(r) = sim.ctl.take_mission_record(k) {
            record = Some(r);
        }
    }
    let record = record.expect("the controller hands over a record");
    let mid = sim.status();
    // the controller dies; a new one starts idle and takes the record up at the next state
    let mut restarted =
        Controller::new(&s.controller, &TrajectoryConfig::default(), Path::new(".")).unwrap().without_mission();
    restarted.restore_mission(record);
    sim.ctl = restarted;
    sim.step();
    let st = sim.status();
    assert_eq!((st.mission_id, MissionState::from_code(st.state)), (id, MissionState::Active), "{st:?}");
    assert!(
        st.elapsed_s >= mid.elapsed_s,
        "it continues where the session is: {} after {}",
        st.elapsed_s,
        mid.elapsed_s
    );
    let end = sim.until_over(id, 120.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
    // a record of another session is not taken up
    let mut other = sim.ctl.take_mission_record(0).unwrap_or_default();
    other.session_start_ns = 12345;
    let mut fresh =
        Controller::new(&s.controller, &TrajectoryConfig::default(), Path::new(".")).unwrap().without_mission();
    fresh.restore_mission(other);
    let now = sim.k * PERIOD_NS;
    fresh.step(now, &sim.plant.measure(now));
    assert_eq!(MissionState::from_code(fresh.mission_status(now).state), MissionState::Idle);
}

/// What a robot team gets with nothing set (issue 26): the deploy profile
/// (`scenarios/deploy.toml`, idle at start) given missions.
mod deploy_defaults {
    use super::*;
    use shared_types::mission::GotoSpec;

    /// The rows of mission `id` while it was in force.
    fn of(sim: &Sim, id: u64) -> Vec<Row> {
        sim.rows
            .iter()
            .filter(|r| r.status.mission_id == id && r.status.state == MissionState::Active as u32)
            .copied()
            .collect()
    }

    fn errors(rows: &[Row]) -> (f64, f64) {
        let e: Vec<f64> = rows.iter().map(|x| dist(x.h, x.h_d)).collect();
        (e.iter().sum::<f64>() / e.len() as f64, e.iter().cloned().fold(0.0, f64::max))
    }

    fn run(spec: &MissionSpec, limit_s: f64) -> (Sim, MissionStatus, Vec<Row>) {
        let mut sim = Sim::new(&Scenario::deploy(), true);
        sim.run(2.0);
        let r = sim.send(spec);
        assert_eq!(r.accepted, 1, "{r:?}");
        let end = sim.until_over(r.mission_id, limit_s);
        let rows = of(&sim, r.mission_id);
        (sim, end, rows)
    }

    /// Between the first motion and the goal the robot never comes to rest; the lowest speed
    /// of h there, and the mean.
    fn speeds(rows: &[Row]) -> (f64, f64) {
        let moving = |r: &Row| r.u.abs() > 0.02;
        let (a, b) = (rows.iter().position(moving).unwrap(), rows.iter().rposition(moving).unwrap());
        let v: Vec<f64> = rows[a..=b].iter().map(|r| r.u.hypot(0.2 * r.w)).collect();
        (v.iter().cloned().fold(f64::INFINITY, f64::min), v.iter().sum::<f64>() / v.len() as f64)
    }

    #[test]
    fn the_readme_square_tracks_to_the_centimetre() {
        let (sim, end, rows) = run(&square(), 120.0);
        assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
        let (mean, max) = errors(&rows);
        eprintln!("square with the deploy defaults: mean {mean:.4} m, max {max:.4} m, goal {:.4} m", end.goal_dist_m);
        assert!(mean <= 0.010 && max <= 0.030, "mean {mean}, max {max}");
        within_limits(&sim.rows, &sim.limits);
    }

    #[test]
    fn a_goto_ends_on_its_goal_and_heading_and_is_declared_at_once() {
        let spec = MissionSpec { goto: Some(GotoSpec { x: 1.5, y: 0.8, heading: Some(1.0) }), ..Default::default() };
        let (sim, end, rows) = run(&spec, 120.0);
        assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
        assert!(end.goal_dist_m <= 0.02 && end.goal_heading_rad <= 0.05, "{end:?}");
        assert_eq!((end.goal_tolerance_m, end.heading_tolerance_rad), (0.02, 0.05));
        // declared within 2 s of the reference's end
        // (none of its active rows has the reference over: declared at the step it ended)
        let over = rows.iter().position(|r| r.status.time_left_s <= 0.0).unwrap_or(rows.len());
        let declared = (rows.len() - over) as f64 * 0.1;
        eprintln!(
            "goto: {:.4} m, {:.4} rad from the goal, declared {declared:.1} s after the reference ended",
            end.goal_dist_m, end.goal_heading_rad
        );
        assert!(declared <= 2.0, "{declared} s");
        assert!(!end.dist_error_m.is_nan(), "the last distance error is kept after success");
        within_limits(&sim.rows, &sim.limits);
    }

    fn check_curve(name: &str, waypoints: Vec<Vec<f64>>, limit_s: f64) {
        let spec = MissionSpec { name: name.into(), path: Some(PathSpec { waypoints }), ..Default::default() };
        let (sim, end, rows) = run(&spec, limit_s);
        assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{name}: {end:?}");
        let (mean, max) = errors(&rows);
        let (slowest, mean_speed) = speeds(&rows);
        // the speed the profile allows: the reference's own mean speed over the same span
        let moving = |r: &Row| r.u.abs() > 0.02;
        let (a, b) = (rows.iter().position(moving).unwrap(), rows.iter().rposition(moving).unwrap());
        let ref_speed: f64 =
            rows[a..b].windows(2).map(|w| dist(w[1].h_d, w[0].h_d) / 0.1).sum::<f64>() / (b - a) as f64;
        eprintln!(
            "{name}: mean error {mean:.4} m (max {max:.4}), slowest {slowest:.3} m/s, mean speed {mean_speed:.3} m/s \
             against the profile's {ref_speed:.3} m/s, {:.1} s",
            rows.len() as f64 * 0.1
        );
        assert!(slowest > 0.02, "{name}: came to rest on the way ({slowest} m/s)");
        assert!(mean_speed >= 0.7 * ref_speed, "{name}: {mean_speed} against {ref_speed}");
        assert!(mean <= 0.02, "{name}: mean error {mean}");
        within_limits(&sim.rows, &sim.limits);
    }

    #[test]
    fn a_quarter_circle_as_sixteen_waypoints_is_driven_without_stopping() {
        let pts = (1..=16)
            .map(|k| {
                let ang = std::f64::consts::FRAC_PI_2 * k as f64 / 16.0;
                vec![ang.sin(), 1.0 - ang.cos()]
            })
            .collect();
        check_curve("quarter circle", pts, 60.0);
    }

    #[test]
    fn a_dense_s_path_is_driven_without_stopping() {
        // an S of 2 m as a planner sends it: a pose every 5 cm
        let pts = (1..=40)
            .map(|k| {
                let x = 0.05 * k as f64;
                vec![x, 0.25 * (1.0 - (std::f64::consts::PI * x).cos())]
            })
            .collect();
        check_curve("dense S", pts, 60.0);
    }

    #[test]
    fn a_path_sent_three_times_in_quick_succession_is_driven_once() {
        let mut sim = Sim::new(&Scenario::deploy(), true);
        sim.run(2.0);
        let l = MissionSpec {
            path: Some(PathSpec { waypoints: vec![vec![0.8, 0.0], vec![0.8, 0.6]] }),
            ..Default::default()
        };
        let ids: Vec<u64> = (0..3)
            .map(|_| {
                let r = sim.send(&l);
                sim.run(0.1);
                r.mission_id
            })
            .collect();
        let end = sim.until_over(ids[2], 60.0);
        assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded);
        sim.run(20.0);
        // the second never ran (the third dropped it); the first was brought to rest at once
        let active = |id: u64| {
            sim.rows
                .iter()
                .filter(|r| r.status.mission_id == id && r.status.state == MissionState::Active as u32)
                .count()
        };
        assert_eq!(active(ids[1]), 0, "mission {} was dropped, not queued", ids[1]);
        let why = format!("preempted by mission {}", ids[2]);
        assert!(
            sim.rows.iter().any(|r| r.status.mission_id == ids[0] && r.status.reason.as_str() == why),
            "mission {} says it was {why}",
            ids[0]
        );
        // the L driven once: h's path as long as the L (1.4 m) and its corner turned in place
        // (a quarter of a circle of radius a, 0.31 m), not twice that
        let travelled: f64 = sim.rows.windows(2).map(|w| dist(w[1].h, w[0].h)).sum();
        assert!(travelled < 2.0, "travelled {travelled} m for an L of 1.4 m and its corner");
        assert_eq!(sim.status().queued, 0);
        assert_eq!(MissionState::from_code(sim.status().state), MissionState::Succeeded, "nothing ran after it");
    }
}

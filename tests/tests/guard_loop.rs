//! The collision guard in the closed loop, in process and deterministic: plant-sim's real-time
//! core (`RealTimePlant`: its world of walls and sonar, the guard on every command) and the
//! controller's core, stepped on a simulated clock. What the process tests show with the real
//! binaries, here with every period inspected.

use std::path::Path;

use controller::Controller;
use plant_sim::node::{RealTimePlant, Timing};
use plant_sim::world::{Appearing, Map, Segment, SonarConfig, SonarRing, World};
use plant_sim::Plant;
use shared_types::collision_guard::{CollisionGuard, GuardRules};
use shared_types::command_check::CommandRules;
use shared_types::config::Scenario;
use shared_types::messages::{GUARD_BUMPER, GUARD_LIMITING, GUARD_STOPPED, TELEMETRY_ADAPTING, TELEMETRY_GUARDED};
use shared_types::mission::{GotoSpec, MissionRequest, MissionSpec, MissionState, MissionStatus, PathSpec};
use shared_types::{RobotState, Telemetry};

const MS: u64 = 1_000_000;

/// One period of the loop.
#[derive(Debug, Clone, Copy)]
struct Row {
    t: f64,
    /// The true axle pose (x, y, psi) and speed u.
    x: f64,
    y: f64,
    u: f64,
    state: RobotState,
    tel: Telemetry,
    status: MissionStatus,
}

struct Loop {
    core: RealTimePlant,
    ctl: Controller,
    now: u64,
    rows: Vec<Row>,
    scenario: Scenario,
}

fn room() -> Map {
    Map::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../maps/room.map")).unwrap()
}

impl Loop {
    /// The deploy profile (idle at start) in `map` with walls `appear`ing, the robot's point of
    /// interest at `h0` facing +x.
    fn new(map: Map, appear: Vec<Appearing>, h0: [f64; 2], tweak: impl FnOnce(&mut Scenario)) -> Loop {
        let mut sc = Scenario::deploy();
        sc.plant.initial_h = h0;
        tweak(&mut sc);
        let plant = Plant::new(&sc.plant, sc.controller.a).unwrap();
        let rules = CommandRules::new(&sc.plant.limits, 2.0, 100 * MS);
        let timing = Timing { period_s: 0.1, time_scale: 1.0, command_timeout_ns: 250 * MS, start_ns: 0, rules };
        let sonar = SonarRing::new(SonarConfig { layout: sc.sensors.layout(), ..SonarConfig::default() });
        let world = World::new(map, sc.guard.radius_m, sonar, appear);
        let guard = CollisionGuard::new(GuardRules::new(&sc.guard, sc.sensors.layout(), 0.1));
        let core = RealTimePlant::new(plant, timing, world, guard);
        let ctl = Controller::new(&sc.controller, &sc.trajectory, Path::new(".")).unwrap().without_mission();
        Loop { core, ctl, now: 0, rows: vec![], scenario: sc }
    }

    fn step(&mut self) {
        self.now += 100 * MS;
        self.core.handle_tick(self.now, 0);
        let st = self.core.publish(self.now);
        let cmd = self.ctl.step(self.now + MS, &st);
        self.core.handle_command(self.now + MS, cmd);
        let s = *self.core.plant().true_state();
        self.rows.push(Row {
            t: self.now as f64 * 1e-9,
            x: s[0],
            y: s[1],
            u: s[3],
            state: st,
            tel: *self.ctl.telemetry(),
            status: self.ctl.mission_status(self.now),
        });
    }

    fn run(&mut self, s: f64) {
        for _ in 0..(s * 10.0).round() as u64 {
            self.step();
        }
    }

    fn send(&mut self, spec: &MissionSpec) -> u64 {
        let r = self.ctl.handle_request(&MissionRequest::send(7, spec).unwrap());
        assert_eq!(r.accepted, 1, "{r:?}");
        r.mission_id
    }

    /// Steps until mission `id` ends (at most `limit_s`); its last status.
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

    /// The smallest gap between the body and any wall over the run [m].
    fn closest(&self) -> f64 {
        let map = self.core.world().map();
        self.rows
            .iter()
            .map(|r| map.nearest((r.x, r.y)).map_or(f64::INFINITY, |(_, d)| d) - 0.25)
            .fold(f64::INFINITY, f64::min)
    }
}

fn goto(x: f64, y: f64) -> MissionSpec {
    MissionSpec { goto: Some(GotoSpec { x, y, heading: None }), ..Default::default() }
}

#[test]
fn a_goto_into_the_wall_is_blocked_short_of_it_holds_the_adaptation_and_fails_with_the_reason() {
    let mut l = Loop::new(room(), vec![], [0.2, 0.0], |s| s.controller.mission.blocked_fail_s = 8.0);
    l.run(1.0);
    // the front wall is at x = 4.5: a goal 1.5 m behind it
    let id = l.send(&goto(6.0, 0.0));
    let end = l.until_over(id, 120.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Failed, "{end:?}");
    let why = end.reason.as_str();
    assert!(why.contains("blocked for 8.") && why.contains("obstacle") && why.contains("m ahead"), "{why}");
    let blocked: Vec<&Row> = l.rows.iter().filter(|r| r.status.state == MissionState::Blocked as u32).collect();
    assert!(blocked.len() >= 70, "blocked for {} periods", blocked.len());
    assert!(blocked[0].status.reason.as_str().contains("m ahead"), "{:?}", blocked[0].status.reason.as_str());
    // short of the wall by the standoff, no contact ever
    let gap = l.closest();
    eprintln!("goto into the wall: rests {gap:.3} m from it");
    assert!(gap >= l.scenario.guard.standoff_m, "closest {gap:.3} m");
    assert!(l.rows.iter().all(|r| r.state.guard().flags & GUARD_BUMPER == 0), "no bumper");
    // the estimate does not learn from the periods the guard changed
    let guarded: Vec<&Row> = l.rows.iter().filter(|r| r.tel.flags & TELEMETRY_GUARDED != 0).collect();
    assert!(!guarded.is_empty());
    assert!(guarded.iter().all(|r| r.tel.flags & TELEMETRY_ADAPTING == 0), "adaptation held");
    let mut held = 0;
    for w in l.rows.windows(2) {
        if w[1].tel.flags & TELEMETRY_GUARDED != 0 {
            assert_eq!(w[0].tel.theta_hat, w[1].tel.theta_hat, "theta^ moved in a guarded period at {}", w[1].t);
            held += 1;
        }
    }
    assert!(held > 50);
    let c = l.core.guard().counts();
    assert!(c.limited > 0 && c.stopped > 0, "{c:?}");
}

#[test]
fn a_wall_that_appears_in_the_path_is_stopped_for_whenever_the_distance_allows() {
    // the robot at top speed (a goto far down the room's length), a wall appears across its
    // path `ahead` metres before the body; it must stop short whenever
    // ahead >= v^2 / (2 decel) + v T (the guard's own bound), and never touches otherwise either
    // unless the distance is below what the wheels can brake in
    let sc = Scenario::deploy();
    let rules = GuardRules::new(&sc.guard, sc.sensors.layout(), 0.1);
    let mut outcomes = vec![];
    for ahead in [0.3, 0.6, 0.9, 1.2, 1.6, 2.0] {
        let long_room = Map::parse("LINES\n-2000 -3000 30000 -3000\n-2000 3000 30000 3000\n").unwrap();
        // find when the robot passes x = 3 m at cruise, then let a wall appear `ahead` before it
        let top = |s: &mut Scenario| s.controller.mission.speed_fraction = 1.0;
        let mut probe = Loop::new(long_room.clone(), vec![], [0.2, 0.0], top);
        probe.run(1.0);
        probe.send(&goto(15.0, 0.0));
        while probe.rows.last().unwrap().x < 3.0 {
            probe.step();
        }
        let at = probe.now;
        let v = probe.rows.last().unwrap().u;
        let x_front = probe.rows.last().unwrap().x + 0.25;
        let wall_x = x_front + ahead;
        let wall = Segment { a: (wall_x, -2.0), b: (wall_x, 2.0) };
        let mut l = Loop::new(long_room, vec![Appearing { at_ns: at, wall }], [0.2, 0.0], top);
        l.run(1.0);
        l.send(&goto(15.0, 0.0));
        l.run((at as f64 * 1e-9) - 1.0 + 30.0);
        let bound = rules.stopping_distance(v) + sc.guard.standoff_m;
        let gap = l.closest();
        let touched = l.rows.iter().any(|r| r.state.guard().flags & GUARD_BUMPER != 0) || gap < 0.004;
        eprintln!("a wall {ahead} m ahead at {v:.2} m/s: bound {bound:.2} m; closest {gap:.3} m, touched {touched}");
        if ahead >= bound {
            assert!(gap >= sc.guard.standoff_m && !touched, "{ahead} m ahead (bound {bound:.2}): closest {gap:.3}");
        }
        if ahead < v * v / (2.0 * sc.plant.limits.du_max) {
            assert!(touched || gap < 0.05, "{ahead} m cannot be braked in at du_max, yet it stayed {gap:.3} clear");
        }
        outcomes.push((ahead, touched));
    }
    assert!(outcomes.iter().any(|o| !o.1) && outcomes.iter().any(|o| o.1), "both sides of the bound: {outcomes:?}");
}

#[test]
fn passing_a_wall_at_half_a_metre_and_the_eight_in_the_open_need_no_intervention() {
    // along the room's right wall (y = -2): a path at y = -1.5, the body's edge 0.25 m from it,
    // before the box
    let mut l = Loop::new(room(), vec![], [-1.0, -1.5], |_| {});
    l.run(1.0);
    let path = MissionSpec { path: Some(PathSpec { waypoints: vec![vec![1.5, 0.0]] }), ..Default::default() };
    let id = l.send(&path);
    let end = l.until_over(id, 60.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Succeeded, "{end:?}");
    let c = l.core.guard().counts();
    assert_eq!((c.limited, c.stopped, c.bumper), (0, 0, 0), "no false stops passing the wall: {c:?}");
    // the author's eight in the open part of the room, 0.5 m or more from every wall
    let mut l = Loop::new(room(), vec![], [0.25, 1.0], |_| {});
    l.run(1.0);
    let eight = MissionSpec {
        trajectory: Some(shared_types::config::TrajectoryConfig::Eight { radius: 1.0, omega: 0.25, start: [0.0, 0.0] }),
        ..Default::default()
    };
    l.send(&eight);
    l.run(60.0);
    let c = l.core.guard().counts();
    let worst = l.rows.iter().map(|r| r.state.guard().clearance_m).fold(f64::INFINITY, f64::min);
    eprintln!("the eight in the room: {} commands guarded, closest clearance ahead {worst:.2} m", c.commands);
    assert!(l.closest() > 0.3, "{}", l.closest());
    assert_eq!((c.limited, c.stopped, c.bumper), (0, 0, 0), "no false stops on the eight: {c:?}");
    assert!(l.rows.iter().all(|r| r.state.guard().flags & (GUARD_LIMITING | GUARD_STOPPED) == 0));
}

#[test]
fn with_the_sonar_off_the_guard_caps_the_speed_and_the_bumper_stops_and_lets_it_back_away() {
    // no sonar, guard forced on: every sector unknown, the robot at most unknown_speed_mps;
    // driven into the wall it touches at that speed, and the bumper stops it
    let mut l = Loop::new(room(), vec![], [3.5, 0.0], |s| {
        s.sensors.sonar = shared_types::config::SonarKind::None;
        s.guard.enabled = Some(true);
        s.controller.mission.blocked_fail_s = 20.0;
    });
    l.run(1.0);
    let id = l.send(&goto(6.0, 0.0));
    let end = l.until_over(id, 200.0);
    assert_eq!(MissionState::from_code(end.state), MissionState::Failed, "{end:?}");
    let cap = l.scenario.guard.unknown_speed_mps;
    let fastest = l.rows.iter().map(|r| r.u).fold(0.0, f64::max);
    assert!(fastest <= cap * 1.05, "capped at {cap}: {fastest}");
    let bumped = l.rows.iter().position(|r| r.state.guard().flags & GUARD_BUMPER != 0).expect("the bumper was pressed");
    // stopped at once: from the period after the press the wheels get no forward command
    let after = &l.rows[bumped + 1..];
    assert!(after.iter().all(|r| r.u <= l.rows[bumped].u + 1e-9), "no faster after the press");
    assert!(after.iter().skip(5).all(|r| r.u.abs() < 0.01), "at rest against the wall");
    assert!(end.reason.as_str().contains("bumper pressed"), "{:?}", end.reason.as_str());
    // moving away is allowed: a goto behind the robot (it turns in place, then drives off)
    let x_at_wall = l.rows.last().unwrap().x;
    // (a goto's coordinates are relative to where the robot is: 1 m behind it)
    l.send(&goto(-1.0, 0.0));
    l.run(40.0);
    let x = l.rows.last().unwrap().x;
    assert!(
        x < x_at_wall - 0.3,
        "it came away from the wall: {x_at_wall:.2} -> {x:.2}; {:?}",
        l.ctl.mission_status(l.now)
    );
}

//! The simulated robot as the controller sees it: a command in, the model advanced over one
//! control period by RK4 substeps with the command held, a measured state out.
//!
//! The plant enforces the robot's limits itself, whatever it is sent: a command is clamped to the
//! velocity limits (a non-finite one is treated as a stop) and the model clamps accelerations.
//! Options, each off unless configured: the wheels as eq. (1) or as a firmware servo, command
//! delay (whole periods and seconds), measurement delay, quantisation of the reported state,
//! firmware ramp, dead zone, disturbances, measurement noise, a load put on at a given time, a
//! parameter mismatch.

use std::collections::VecDeque;

use shared_types::config::{DeadZoneConfig, PlantConfig, PlantModel, Quantization, RampConfig};
use shared_types::{ConfigError, RobotState, Theta, VelocityCommand};

use crate::load::loaded_theta;
use crate::model::{Model, ModelState};
use crate::noise::MeasurementNoise;
use crate::quantize::quantize;
use crate::servo::Servo;

/// Shortest period the buffers are sized for [s] (the processes run at most at 1 kHz).
const MIN_PERIOD_S: f64 = 1e-3;

/// A queue with room for `delay_s` worth of entries at the shortest period, allocated once.
fn timed_queue<T>(delay_s: f64, step_s: f64) -> VecDeque<T> {
    VecDeque::with_capacity((delay_s / step_s.min(MIN_PERIOD_S)).ceil() as usize + 4)
}

/// A fixed-length FIFO of commands: the delay of N control periods (allocated once).
#[derive(Debug, Clone)]
struct DelayLine {
    slots: Vec<[f64; 2]>,
    next: usize,
}

impl DelayLine {
    fn new(periods: usize) -> Self {
        Self { slots: vec![[0.0; 2]; periods], next: 0 }
    }

    /// Pushes `v` and returns the command from N periods ago (zero at start).
    fn push(&mut self, v: [f64; 2]) -> [f64; 2] {
        if self.slots.is_empty() {
            return v;
        }
        let out = std::mem::replace(&mut self.slots[self.next], v);
        self.next = (self.next + 1) % self.slots.len();
        out
    }
}

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct Plant {
    model: Model,
    load_at: Option<(f64, Theta)>,
    state: ModelState,
    t: f64,
    substep: f64,
    delay: DelayLine,
    /// Commands waiting for their time on the wheels: (time they act from [s], command).
    in_flight: VecDeque<(f64, [f64; 2])>,
    command_delay_s: f64,
    /// The command on the wheels now (after both delays).
    acting: [f64; 2],
    /// Past true states for the measurement delay: (time [s], state).
    history: VecDeque<(f64, ModelState)>,
    measurement_delay_s: f64,
    quantize: Quantization,
    servo: Option<Servo>,
    ramp: Option<RampConfig>,
    setpoint: [f64; 2],
    /// The servo's profiled setpoint.
    servo_profile: [f64; 2],
    dead_zone: Option<DeadZoneConfig>,
    noise: Option<MeasurementNoise>,
    seq: u64,
}

impl Plant {
    /// Builds the plant; `a` converts the configured initial point of interest to the axle centre.
    pub fn new(cfg: &PlantConfig, a: f64) -> Result<Self, ConfigError> {
        let mut theta = cfg.theta.resolve("plant.theta")?;
        if let Some(m) = cfg.mismatch {
            theta = theta.scaled(m);
        }
        let mut load_at = cfg.load.map(|l| (l.at_s, loaded_theta(theta, &l)));
        if let Some((at, loaded)) = load_at {
            if at <= 0.0 {
                theta = loaded;
                load_at = None;
            }
        }
        let psi = cfg.initial_psi;
        let state = ModelState::new(cfg.initial_h[0] - a * psi.cos(), cfg.initial_h[1] - a * psi.sin(), psi, 0.0, 0.0);
        let disturbance = cfg.disturbance.unwrap_or_default();
        let mut history = timed_queue(cfg.measurement_delay_s, cfg.substep_s);
        history.push_back((0.0, state));
        Ok(Self {
            model: Model { theta, limits: cfg.limits, disturbance },
            load_at,
            state,
            t: 0.0,
            substep: cfg.substep_s,
            delay: DelayLine::new(cfg.delay_periods as usize),
            in_flight: timed_queue(cfg.command_delay_s, cfg.substep_s),
            command_delay_s: cfg.command_delay_s,
            acting: [0.0; 2],
            history,
            measurement_delay_s: cfg.measurement_delay_s,
            quantize: cfg.quantize,
            servo: (cfg.model == PlantModel::Servo).then_some(Servo {
                limits: cfg.limits,
                lag_s: cfg.servo_lag_s,
                disturbance,
            }),
            ramp: cfg.ramp,
            setpoint: [0.0; 2],
            servo_profile: [0.0; 2],
            dead_zone: cfg.dead_zone,
            noise: cfg.noise.map(MeasurementNoise::new),
            seq: 0,
        })
    }

    /// The true state [x, y, psi, u, w] of the axle centre.
    pub fn true_state(&self) -> &ModelState {
        &self.state
    }

    /// The parameters currently in force (they change when a load is put on).
    pub fn theta(&self) -> Theta {
        self.model.theta
    }

    /// The limits in force.
    pub fn limits(&self) -> shared_types::config::Limits {
        self.model.limits
    }

    /// Changes the limits (the firmware emulator applies the client's SETV/SETA/SETRV/SETRA).
    pub fn set_limits(&mut self, limits: shared_types::config::Limits) {
        self.model.limits = limits;
        if let Some(s) = &mut self.servo {
            s.limits = limits;
        }
    }

    /// A wall stops the robot: the true state goes back to `at` with both velocities zero (the
    /// wheels stall), and the servo's profile restarts from rest.
    pub fn stall(&mut self, at: &ModelState) {
        self.state = ModelState::new(at[0], at[1], at[2], 0.0, 0.0);
        self.servo_profile = [0.0; 2];
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The command clamped to the velocity limits; a command with any non-finite component is
    /// a stop (both components 0: the robot decelerates at its limits).
    pub fn clamp_command(&self, cmd: &VelocityCommand) -> [f64; 2] {
        let lim = &self.model.limits;
        if !(cmd.u_ref.is_finite() && cmd.w_ref.is_finite()) {
            return [0.0, 0.0];
        }
        [cmd.u_ref.clamp(-lim.u_max, lim.u_max), cmd.w_ref.clamp(-lim.w_max, lim.w_max)]
    }

    /// The true state `measurement_delay_s` ago (the current one without a delay).
    fn delayed_state(&mut self) -> ModelState {
        if self.measurement_delay_s <= 0.0 {
            return self.state;
        }
        let at = self.t - self.measurement_delay_s + 1e-9;
        while self.history.len() >= 2 && self.history[1].0 <= at {
            self.history.pop_front();
        }
        self.history.front().map_or(self.state, |&(_, s)| s)
    }

    /// The measured state, stamped `timestamp_ns`: delayed, noisy and quantised as configured.
    pub fn measure(&mut self, timestamp_ns: u64) -> RobotState {
        self.seq += 1;
        let s = self.delayed_state();
        let mut m = RobotState {
            timestamp_ns,
            seq: self.seq,
            x: s[0],
            y: s[1],
            psi: s[2],
            u: s[3],
            w: s[4],
            ..Default::default()
        };
        if let Some(n) = &mut self.noise {
            n.apply(&mut m);
        }
        quantize(&mut m, self.quantize);
        m
    }

    /// Advances `dt` seconds with `cmd` held (after the configured delays).
    pub fn step(&mut self, dt: f64, cmd: &VelocityCommand) {
        self.command(cmd);
        self.integrate(dt);
    }

    /// `cmd` is the period's command: it enters the delays (one period of `delay_periods` per
    /// call) and acts from now, or when its delay is over.
    pub fn command(&mut self, cmd: &VelocityCommand) {
        let delayed = self.delay.push(self.clamp_command(cmd));
        if self.command_delay_s > 0.0 {
            self.in_flight.push_back((self.t + self.command_delay_s, delayed));
        } else {
            self.acting = delayed;
        }
    }

    /// Advances `dt` seconds under the commands given so far (a period cut into pieces: call
    /// [`Self::command`] once, then this for each piece).
    pub fn integrate(&mut self, dt: f64) {
        let n = ((dt / self.substep) - 1e-9).ceil().max(1.0) as u32;
        let h = dt / n as f64;
        for _ in 0..n {
            // a command acts from the first substep that starts at or after its time
            while self.in_flight.front().is_some_and(|&(at, _)| at <= self.t + 1e-9) {
                self.acting = self.in_flight.pop_front().map_or(self.acting, |(_, c)| c);
            }
            let target = self.acting;
            if let Some((at, theta)) = self.load_at {
                if self.t >= at {
                    self.model.theta = theta;
                    self.load_at = None;
                }
            }
            self.setpoint = match &self.ramp {
                Some(r) => [
                    self.setpoint[0] + (target[0] - self.setpoint[0]).clamp(-r.du_max * h, r.du_max * h),
                    self.setpoint[1] + (target[1] - self.setpoint[1]).clamp(-r.dw_max * h, r.dw_max * h),
                ],
                None => target,
            };
            let mut input = self.setpoint;
            if let Some(dz) = &self.dead_zone {
                if input[0].abs() < dz.u {
                    input[0] = 0.0;
                }
                if input[1].abs() < dz.w {
                    input[1] = 0.0;
                }
            }
            self.state = match &self.servo {
                Some(servo) => servo.step(&self.state, &mut self.servo_profile, input, h),
                None => self.model.rk4(&self.state, input, h),
            };
            self.t += h;
            if self.measurement_delay_s > 0.0 {
                self.history.push_back((self.t, self.state));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::{LoadConfig, NoiseConfig};

    fn cmd(u: f64, w: f64) -> VelocityCommand {
        VelocityCommand { u_ref: u, w_ref: w, ..Default::default() }
    }

    #[test]
    fn starts_with_the_point_of_interest_where_configured() {
        let p = Plant::new(&PlantConfig::default(), 0.2).unwrap();
        let s = p.true_state();
        assert!((s[0] - 0.0).abs() < 1e-15 && s[1] == 0.0);
    }

    #[test]
    fn delay_shifts_the_response_by_whole_periods() {
        let mut direct = Plant::new(&PlantConfig::default(), 0.2).unwrap();
        let mut delayed = Plant::new(&PlantConfig { delay_periods: 2, ..Default::default() }, 0.2).unwrap();
        let mut trace = vec![];
        for k in 0..10 {
            let c = if k == 0 { cmd(0.3, 0.0) } else { cmd(0.0, 0.0) };
            direct.step(0.1, &c);
            delayed.step(0.1, &c);
            trace.push((direct.true_state()[3], delayed.true_state()[3]));
        }
        assert!(trace[0].0 > 0.0 && trace[0].1 == 0.0 && trace[1].1 == 0.0 && trace[2].1 > 0.0);
        assert!((trace[0].0 - trace[2].1).abs() < 1e-12);
    }

    #[test]
    fn command_delay_in_seconds_shifts_the_response_within_a_period() {
        let mut direct = Plant::new(&PlantConfig::default(), 0.2).unwrap();
        let mut delayed = Plant::new(&PlantConfig { command_delay_s: 0.25, ..Default::default() }, 0.2).unwrap();
        let mut trace = vec![];
        for _ in 0..10 {
            direct.step(0.05, &cmd(0.3, 0.0));
            delayed.step(0.05, &cmd(0.3, 0.0));
            trace.push((direct.true_state()[3], delayed.true_state()[3]));
        }
        // 0.25 s is 5 periods of 0.05 s: nothing moves for 0.25 s, then the same response
        assert!(trace[4].1 == 0.0 && trace[5].1 > 0.0);
        assert!((trace[0].0 - trace[5].1).abs() < 1e-12 && (trace[3].0 - trace[8].1).abs() < 1e-12);
    }

    #[test]
    fn measurement_delay_reports_the_past_state() {
        let mut p = Plant::new(&PlantConfig { measurement_delay_s: 0.2, ..Default::default() }, 0.2).unwrap();
        let mut truth = vec![];
        for _ in 0..10 {
            truth.push(p.true_state()[3]);
            p.step(0.1, &cmd(0.3, 0.0));
        }
        let m = p.measure(0);
        assert_eq!(m.u, truth[8], "the state 0.2 s ago is reported");
        assert!(m.u < p.true_state()[3]);
    }

    #[test]
    fn servo_plant_reaches_the_command_and_ignores_theta() {
        let cfg = PlantConfig { model: PlantModel::Servo, ..Default::default() };
        let mut p = Plant::new(&cfg, 0.2).unwrap();
        let mut heavy = Plant::new(&PlantConfig { load: Some(LoadConfig::default()), ..cfg.clone() }, 0.2).unwrap();
        for _ in 0..40 {
            p.step(0.1, &cmd(0.4, 0.5));
            heavy.step(0.1, &cmd(0.4, 0.5));
        }
        assert!((p.true_state()[3] - 0.4).abs() < 1e-12 && (p.true_state()[4] - 0.5).abs() < 1e-12);
        assert_eq!(p.true_state(), heavy.true_state());
    }

    #[test]
    fn quantisation_rounds_what_is_reported_only() {
        let cfg = PlantConfig { quantize: Quantization::MmDeg, ..Default::default() };
        let mut p = Plant::new(&cfg, 0.2).unwrap();
        for _ in 0..7 {
            p.step(0.1, &cmd(0.3, 0.2));
        }
        let m = p.measure(0);
        let deg = m.w.to_degrees();
        assert!((deg - deg.round()).abs() < 1e-9 && (m.x * 1e3 - (m.x * 1e3).round()).abs() < 1e-9);
        assert_ne!(m.w, p.true_state()[4]);
    }

    #[test]
    fn non_finite_commands_stop_the_robot_and_limits_clamp() {
        let p = Plant::new(&PlantConfig::default(), 0.2).unwrap();
        assert_eq!(p.clamp_command(&cmd(f64::NAN, f64::INFINITY)), [0.0, 0.0]);
        assert_eq!(p.clamp_command(&cmd(f64::NAN, 0.5)), [0.0, 0.0], "one bad component stops both");
        assert_eq!(p.clamp_command(&cmd(0.3, f64::NEG_INFINITY)), [0.0, 0.0]);
        assert_eq!(p.clamp_command(&cmd(5.0, -5.0)), [0.75, -1.745]);
    }

    #[test]
    fn ramp_limits_the_setpoint_rate() {
        let cfg = PlantConfig {
            ramp: Some(RampConfig { du_max: 0.1, dw_max: 0.1 }),
            limits: shared_types::config::Limits { du_max: 100.0, ..Default::default() },
            ..Default::default()
        };
        let mut p = Plant::new(&cfg, 0.2).unwrap();
        p.step(1.0, &cmd(0.5, 0.0));
        // after 1 s the setpoint reached only 0.1 m/s, so the speed is below 0.1 / theta_4
        assert!(p.true_state()[3] < 0.1 / 0.9965 && p.true_state()[3] > 0.0);
    }

    #[test]
    fn dead_zone_swallows_small_commands() {
        let cfg = PlantConfig { dead_zone: Some(DeadZoneConfig { u: 0.05, w: 0.1 }), ..Default::default() };
        let mut p = Plant::new(&cfg, 0.2).unwrap();
        p.step(1.0, &cmd(0.04, 0.09));
        assert_eq!((p.true_state()[3], p.true_state()[4]), (0.0, 0.0));
    }

    #[test]
    fn load_is_put_on_at_its_time() {
        let cfg = PlantConfig { load: Some(LoadConfig { at_s: 1.0, ..Default::default() }), ..Default::default() };
        let mut p = Plant::new(&cfg, 0.2).unwrap();
        let before = p.theta();
        p.step(0.5, &cmd(0.0, 0.0));
        assert_eq!(p.theta(), before);
        p.step(1.0, &cmd(0.0, 0.0));
        assert!(p.theta().get(1) > 2.0 * before.get(1));
    }

    #[test]
    fn noise_is_reproducible() {
        let cfg = PlantConfig { noise: Some(NoiseConfig::default()), ..Default::default() };
        let (mut a, mut b) = (Plant::new(&cfg, 0.2).unwrap(), Plant::new(&cfg, 0.2).unwrap());
        assert_eq!(a.measure(0), b.measure(0));
        assert_ne!(a.measure(1).x, 0.0);
    }
}

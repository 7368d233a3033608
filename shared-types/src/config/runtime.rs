//! Settings of the processes (plant-sim, controller, bridge) that a scenario may set; command-line
//! flags override them. The in-process experiment runner ignores this table.

use serde::{Deserialize, Serialize};

use super::check;
use crate::ConfigError;

/// How a process waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Sleep on an iceoryx2 event until the peer notifies (cheap; tens of microseconds to wake).
    Event,
    /// Spin on the subscriber (lowest latency; takes a whole core: never on a shared core).
    BusyPoll,
}

/// Process settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    /// The robot's state period [s]; default: the scenario's `control_period_s`.
    pub period_s: Option<f64>,
    /// The robot is stopped when no fresh command arrived within this time [s];
    /// default: 2.5 periods.
    pub command_timeout_s: Option<f64>,
    /// The controller reports loss and publishes a zero command when no state arrived within
    /// this time [s]; default: 2.5 periods.
    pub state_timeout_s: Option<f64>,
    /// How the processes wait.
    pub wait: WaitMode,
    /// Interval of the info-level latency summaries [s].
    pub summary_every_s: f64,
    /// The process that talks to the wheels takes a command beyond this many times a velocity
    /// limit for a fault (the robot stops along its limits) rather than clamping it.
    pub command_bound_factor: f64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            period_s: None,
            command_timeout_s: None,
            state_timeout_s: None,
            wait: WaitMode::Event,
            summary_every_s: 5.0,
            command_bound_factor: 2.0,
        }
    }
}

impl RuntimeConfig {
    pub(crate) fn validate(&self, key: &str) -> Result<(), ConfigError> {
        if let Some(p) = self.period_s {
            check::within(&format!("{key}.period_s"), p, 0.001, 1.0)?;
        }
        if let Some(t) = self.command_timeout_s {
            check::within(&format!("{key}.command_timeout_s"), t, 0.001, 60.0)?;
        }
        if let Some(t) = self.state_timeout_s {
            check::within(&format!("{key}.state_timeout_s"), t, 0.001, 60.0)?;
        }
        check::within(&format!("{key}.summary_every_s"), self.summary_every_s, 0.1, 3600.0)?;
        check::within(&format!("{key}.command_bound_factor"), self.command_bound_factor, 1.0, 100.0)?;
        Ok(())
    }
}

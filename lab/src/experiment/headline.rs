//! The headline of a run: the mean distance error over the run and in the scenario's windows,
//! each window named for where it sits against the adaptation's start. `experiment --from-log`
//! prints it for a controller process's log, and so ends `sim-system`.

use std::fmt::Write as _;

use shared_types::config::Scenario;

use super::RunResult;

/// The headline's lines for `result` of `scenario` (no trailing newline).
pub fn headline(scenario: &Scenario, result: &RunResult) -> String {
    let adaptation = &result.run.controller.adaptation;
    let last_t = result.samples.last().map_or(0.0, |s| s.t);
    let mut out =
        format!("mean distance error over {:.0} s of `{}`: {:.4} m", last_t, scenario.name, result.metrics.mean());
    for w in result.metrics.windows() {
        if w.to_s > last_t + scenario.control_period_s + 1e-6 {
            let _ =
                write!(out, "\n  {:>5.0}-{:<5.0} s: not reached (the run ended at {:.0} s)", w.from_s, w.to_s, last_t);
            continue;
        }
        let phase = match (adaptation.enabled, w.to_s <= adaptation.start_s + 1e-9) {
            (true, true) => "  before adaptation",
            (true, false) => "  with adaptation",
            (false, _) => "",
        };
        let _ = write!(out, "\n  {:>5.0}-{:<5.0} s: {:.4} m{phase}", w.from_s, w.to_s, w.mean_dist_error_m);
    }
    out
}

//! Behaviour kept across refactors: every run of every shipped scenario gives, bit for bit, the
//! trace recorded in `tests/data/golden-traces.json` before the crates were split (issue 14).
//!
//! Each run is reduced to a 64-bit FNV-1a digest of every logged sample's fields (their IEEE
//! bits) and every metric (sums over every control period, so a change in any period shows),
//! with the window means and the final estimate kept readable, so that a failure says what
//! moved. `GOLDEN_BLESS=1 cargo test --release -p system-tests --test golden_trace` rewrites
//! the file; do that only for a change that is meant to change the numbers, and say so in the
//! commit.

use std::collections::BTreeMap;

use lab::experiment::{run_scenario, RunResult};
use serde::{Deserialize, Serialize};
use shared_types::config::Scenario;
use system_tests::{scenario_path, workspace_root};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Golden {
    digest: String,
    windows: Vec<f64>,
    theta_hat_final: [f64; 6],
    periods: u64,
}

struct Fnv(u64);

impl Fnv {
    fn f(&mut self, v: f64) {
        for b in v.to_bits().to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn golden(r: &RunResult) -> Golden {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    for s in &r.samples {
        for v in [s.t, s.x_d, s.y_d, s.x, s.y, s.psi, s.u, s.w, s.u_ref, s.w_ref, s.dist_error, s.u_meas, s.w_meas] {
            h.f(v);
        }
        s.theta_hat.iter().for_each(|&v| h.f(v));
    }
    let m = &r.metrics;
    for v in [m.iae, m.ise, m.itae, m.itse, m.energy, m.max, m.mean(), m.saturation_fraction()] {
        h.f(v);
    }
    m.theta_hat_drift().iter().chain(m.theta_hat_peak().iter()).for_each(|&v| h.f(v));
    let windows: Vec<f64> = m.windows().iter().map(|w| w.mean_dist_error_m).collect();
    windows.iter().for_each(|&v| h.f(v));
    Golden {
        digest: format!("{:016x}", h.0),
        windows,
        theta_hat_final: r.samples.last().map_or([0.0; 6], |s| s.theta_hat),
        periods: r.samples.len() as u64,
    }
}

const SCENARIOS: [&str; 5] = ["author-eight", "paper-circle", "paper-eight-load", "paper-longterm", "robustness"];

#[test]
fn every_shipped_run_is_bit_identical_to_the_kept_trace() {
    let file = workspace_root().join("tests/data/golden-traces.json");
    let mut now = BTreeMap::new();
    for name in SCENARIOS {
        let s = Scenario::load(&scenario_path(name)).expect("shipped scenario is valid");
        for r in run_scenario(&s, &workspace_root().join("scenarios")).expect("scenario runs") {
            now.insert(format!("{name}/{}", r.name), golden(&r));
        }
    }
    if std::env::var_os("GOLDEN_BLESS").is_some() {
        std::fs::write(&file, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
        eprintln!("wrote {}", file.display());
        return;
    }
    let kept: BTreeMap<String, Golden> =
        serde_json::from_str(&std::fs::read_to_string(&file).expect("the kept trace")).expect("valid JSON");
    let mut differ = vec![];
    for (run, g) in &now {
        match kept.get(run) {
            None => differ.push(format!("{run}: not in the kept trace")),
            // the digest holds the bits; the readable numbers do not survive JSON exactly
            Some(k) if (&k.digest, k.periods) != (&g.digest, g.periods) => {
                differ.push(format!("{run}: kept {k:?}\n    now {g:?}"))
            }
            Some(_) => {}
        }
    }
    for run in kept.keys().filter(|k| !now.contains_key(*k)) {
        differ.push(format!("{run}: in the kept trace, no longer run"));
    }
    assert!(differ.is_empty(), "runs that changed:\n  {}", differ.join("\n  "));
}

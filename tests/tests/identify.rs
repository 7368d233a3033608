//! `identify`: eq. (1)'s parameters and the delay recovered from logs of simulated runs with a
//! known theta; poor logs refused or warned about with the parameter named.

use std::path::Path;
use std::process::Command;

use lab::experiment::{output, run_scenario};
use shared_types::config::Scenario;
use system_tests::{bin, TempDir};

/// The Pioneer 3-DX without laser (theta_3 and theta_5 well away from zero) driven around the
/// author's eight, adaptation off, acceleration limits out of reach so that eq. (1) holds.
const BASE: &str = r#"
name = "identify"
duration_s = 300.0
[plant]
theta = { preset = "p3dx" }
limits = { du_max = 10.0, dw_max = 10.0 }
[controller]
initial_estimate = { preset = "p3dx", divide_by = 1.5 }
[controller.adaptation]
enabled = false
[trajectory]
kind = "eight"
[[runs]]
name = "clean"
[[runs]]
name = "delayed"
plant = { command_delay_s = 0.25 }
[[runs]]
name = "noisy"
plant = { noise = { seed = 1 } }
"#;

const TRUE: [f64; 6] = [0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590];

fn logs(dir: &Path) {
    let s = Scenario::from_toml_str(BASE, "identify test").unwrap();
    for r in run_scenario(&s, dir).unwrap() {
        output::write_csv(dir, &r).unwrap();
    }
}

struct Run {
    theta: [f64; 6],
    delay_s: f64,
    stderr: String,
    snippet: String,
}

fn identify(log: &Path) -> Run {
    let out = log.with_extension("id.toml");
    let st = Command::new(bin("identify")).arg(log).arg("--out").arg(&out).output().unwrap();
    let stdout = String::from_utf8_lossy(&st.stdout).to_string();
    let stderr = String::from_utf8_lossy(&st.stderr).to_string();
    assert!(st.status.success(), "{stdout}\n{stderr}");
    let snippet = std::fs::read_to_string(&out).unwrap();
    let values: toml::Table = toml::from_str(&snippet).unwrap();
    let theta: Vec<f64> =
        values["initial_estimate"]["values"].as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect();
    let delay_s = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("command-to-motion delay "))
        .and_then(|l| l.trim_end_matches(" s").parse().ok())
        .expect("delay printed");
    println!("{stdout}{stderr}");
    Run { theta: theta.try_into().unwrap(), delay_s, stderr, snippet }
}

#[test]
fn recovers_theta_within_2_percent_and_the_delay_without_noise() {
    let dir = TempDir::new("identify");
    logs(dir.path());
    for (run, delay) in [("clean", 0.0), ("delayed", 0.25)] {
        let r = identify(&dir.path().join(format!("{run}.csv")));
        for (i, (got, want)) in r.theta.iter().zip(TRUE).enumerate() {
            let rel = (got - want).abs() / want.abs();
            assert!(rel < 0.02, "{run}: theta_{} = {got} vs {want} ({:.2}%)", i + 1, rel * 100.0);
        }
        assert!((r.delay_s - delay).abs() < 0.011, "{run}: delay {} vs {delay}", r.delay_s);
        // the snippet is a valid initial estimate for a scenario
        let text = format!("name = \"x\"\nduration_s = 1.0\n[controller]\n{}", r.snippet);
        Scenario::from_toml_str(&text, "snippet").expect("the snippet is usable as initial_estimate");
    }

    // with the author's noise: within 10%, or named as poorly excited
    let r = identify(&dir.path().join("noisy.csv"));
    for (i, (got, want)) in r.theta.iter().zip(TRUE).enumerate() {
        let rel = (got - want).abs() / want.abs();
        let warned = r.stderr.contains(&format!("theta_{} is poorly excited", i + 1));
        assert!(rel < 0.10 || warned, "noisy: theta_{} = {got} vs {want} ({:.1}%), not flagged", i + 1, rel * 100.0);
    }
    for i in [0, 3, 5] {
        let rel = (r.theta[i] - TRUE[i]).abs() / TRUE[i].abs();
        assert!(rel < 0.10, "the well-excited theta_{} is within 10% under noise: {:.1}%", i + 1, rel * 100.0);
    }
    assert!(r.delay_s < 0.05, "noisy: delay {}", r.delay_s);
}

#[test]
fn short_still_and_malformed_logs_get_a_clear_error() {
    let dir = TempDir::new("identify-bad");
    let run = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let st = Command::new(bin("identify")).arg(&p).output().unwrap();
        assert!(!st.status.success());
        String::from_utf8_lossy(&st.stderr).to_string()
    };
    let header = "t,u,w,u_ref,w_ref\n";
    let short: String = (0..20).map(|k| format!("{},0.1,0.1,0.1,0.1\n", k as f64 * 0.1)).collect();
    let e = run("short.csv", &format!("{header}{short}"));
    assert!(e.contains("identify: error:") && e.contains("20 rows"), "{e}");
    let straight: String = (0..400).map(|k| format!("{},0.3,0,0.3,0\n", k as f64 * 0.1)).collect();
    let e = run("straight.csv", &format!("{header}{straight}"));
    assert!(e.contains("theta_2, theta_5, theta_6") && e.contains("never turns"), "{e}");
    let e = run("nan.csv", &format!("{header}0,0.1,0.1,0.1,0.1\n0.1,0.1,NaN,0.1,0.1\n"));
    assert!(e.contains("nan.csv:3") && e.contains("column w"), "{e}");
    let e = run("cols.csv", "t,x,y\n0,1,2\n");
    assert!(e.contains("no column u_meas or u"), "{e}");
}

#[test]
fn a_recording_identifies_as_its_csv_log_does() {
    use recorder::record::{Header, Record, FORMAT_VERSION};
    use shared_types::{RobotState, VelocityCommand};
    let dir = TempDir::new("identify-rec");
    let s = Scenario::from_toml_str(BASE, "identify test").unwrap();
    let r = run_scenario(&s, dir.path()).unwrap().remove(0);
    output::write_csv(dir.path(), &r).unwrap();
    // the same run as the recorder would have kept it: each state, then the command answering it
    let header = Header {
        format_version: FORMAT_VERSION,
        robot: "identify".into(),
        scenario_name: s.name.clone(),
        scenario_toml: BASE.into(),
        scenario_dir: ".".into(),
        run: r.name.clone(),
        software: "test".into(),
        started_ns: 0,
        file_index: 0,
    };
    let rec_dir = dir.path().join("recording");
    let mut w = recorder::writer::Writer::create(&rec_dir, header, Default::default(), 0).unwrap();
    for (k, x) in r.samples.iter().enumerate() {
        let (seq, ts) = (k as u64 + 1, (x.t * 1e9).round() as u64);
        let st = RobotState { timestamp_ns: ts, seq, u: x.u_meas, w: x.w_meas, epoch: 1, ..Default::default() };
        w.write(ts, &Record::State { rx_ns: ts, msg: st }).unwrap();
        let c = VelocityCommand { timestamp_ns: ts, seq, state_seq: seq, u_ref: x.u_ref, w_ref: x.w_ref };
        w.write(ts, &Record::Command { rx_ns: ts, msg: c }).unwrap();
    }
    w.finish().unwrap();
    let from_csv = identify(&dir.path().join(format!("{}.csv", r.name)));
    let from_rec = identify(&rec_dir);
    for i in 0..6 {
        assert!(
            (from_csv.theta[i] - from_rec.theta[i]).abs() <= 1e-9 * from_csv.theta[i].abs(),
            "theta_{}: csv {} recording {}",
            i + 1,
            from_csv.theta[i],
            from_rec.theta[i]
        );
    }
}

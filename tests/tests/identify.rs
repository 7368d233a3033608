//! `identify`: eq. (1)'s parameters and the delay recovered from logs of simulated runs with a
//! known theta; standard deviations that hold over noise seeds; a servo recognised, a
//! saturated log and a jittered one handled; poor logs refused or warned about with the
//! parameter named.

use std::path::Path;
use std::process::Command;

use lab::experiment::{output, run_scenario};
use shared_types::config::Scenario;
use system_tests::{bin, TempDir};

/// The real-time run and the heaviest in-process one take turns, so that the first is not
/// disturbed on two cores.
static HEAVY: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn heavy() -> std::sync::MutexGuard<'static, ()> {
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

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
    // the scenario beside its logs: identify takes the robot's limits from it
    std::fs::write(dir.join("scenario.toml"), BASE).unwrap();
    let s = Scenario::from_toml_str(BASE, "identify test").unwrap();
    for r in run_scenario(&s, dir).unwrap() {
        output::write_csv(dir, &r).unwrap();
    }
}

struct Run {
    theta: [f64; 6],
    std: [f64; 6],
    delay_s: f64,
    stderr: String,
    snippet: String,
}

fn identify(log: &Path) -> Run {
    let out = log.with_extension("id.toml");
    let mut cmd = Command::new(bin("identify"));
    cmd.arg(log).arg("--out").arg(&out);
    // a CSV log's scenario (and run) when it sits beside it; a recording names its own
    let scenario = log.parent().map(|d| d.join("scenario.toml")).filter(|p| p.exists() && log.is_file());
    if let Some(p) = scenario {
        cmd.arg("--scenario").arg(p).arg("--run").arg(log.file_stem().unwrap());
    }
    let st = cmd.output().unwrap();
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
    let std: Vec<f64> = (1..=6)
        .map(|i| {
            let line = stdout.lines().find(|l| l.trim().starts_with(&format!("theta_{i} ="))).expect("theta printed");
            line.rsplit("+-").next().unwrap().trim().parse().unwrap()
        })
        .collect();
    Run { theta: theta.try_into().unwrap(), std: std.try_into().unwrap(), delay_s, stderr, snippet }
}

#[test]
fn recovers_theta_within_2_percent_and_the_delay_without_noise() {
    let _g = heavy();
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
        let warned = r.stderr.contains(&format!("theta_{} is not pinned down", i + 1));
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
    let _g = heavy();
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
    let _g = heavy();
    use recorder::record::{Header, Record, FORMAT_VERSION};
    use shared_types::{RobotState, VelocityCommand};
    let dir = TempDir::new("identify-rec");
    let s = Scenario::from_toml_str(BASE, "identify test").unwrap();
    let r = run_scenario(&s, dir.path()).unwrap().remove(0);
    output::write_csv(dir.path(), &r).unwrap();
    std::fs::write(dir.path().join("scenario.toml"), BASE).unwrap();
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

/// With the author's noise on five seeds (the P3-DX without laser, 300 s, limits out of reach):
/// every theta_i within 3 of its standard deviations of the truth, and within 10% unless it is
/// flagged as not pinned down, in which case the TOML says so too.
#[test]
fn with_noise_the_truth_lies_within_3_standard_deviations_on_every_seed() {
    let _g = heavy();
    let dir = TempDir::new("identify-seeds");
    let seeds = [1u64, 2, 3, 4, 5];
    let mut text = BASE[..BASE.find("[[runs]]").unwrap()].to_string();
    for seed in seeds {
        text += &format!("[[runs]]\nname = \"seed-{seed}\"\nplant = {{ noise = {{ seed = {seed} }} }}\n");
    }
    std::fs::write(dir.path().join("scenario.toml"), &text).unwrap();
    let s = Scenario::from_toml_str(&text, "seeds").unwrap();
    for r in run_scenario(&s, dir.path()).unwrap() {
        output::write_csv(dir.path(), &r).unwrap();
    }
    let mut worst = [0.0f64; 6];
    for seed in seeds {
        let r = identify(&dir.path().join(format!("seed-{seed}.csv")));
        for i in 0..6 {
            let z = (r.theta[i] - TRUE[i]).abs() / r.std[i];
            worst[i] = worst[i].max(z);
            assert!(
                z <= 3.0,
                "seed {seed}: theta_{} = {} +- {} vs {} ({z:.1} SD)",
                i + 1,
                r.theta[i],
                r.std[i],
                TRUE[i]
            );
            let rel = (r.theta[i] - TRUE[i]).abs() / TRUE[i].abs();
            let flagged = r.stderr.contains(&format!("theta_{} is not pinned down", i + 1));
            assert!(rel < 0.10 || flagged, "seed {seed}: theta_{} {:.1}% off, not flagged", i + 1, rel * 100.0);
            assert_eq!(flagged, r.snippet.contains(&format!("theta_{} is NOT pinned down", i + 1)), "the TOML says so");
        }
    }
    println!("largest |error| / SD over the seeds: {worst:.2?}");
}

/// A velocity servo (the firmware's profile, 0.2 s of delay, mm/deg quantisation) is named as
/// such with its delay, and no estimate is written; a log that is mostly at the acceleration
/// limits is refused with the share named; a log with real-time jitter in its steps is accepted.
#[test]
fn a_servo_is_recognised_a_saturated_log_refused_and_a_jittered_one_accepted() {
    let _g = heavy();
    let dir = TempDir::new("identify-kinds");
    let text = r#"
name = "kinds"
duration_s = 300.0
[plant]
theta = { preset = "p3dx-laser" }
[controller]
initial_estimate = { preset = "p3dx-laser", divide_by = 1.5 }
[controller.adaptation]
enabled = false
[trajectory]
kind = "eight"
[[runs]]
name = "servo"
plant = { model = "servo", command_delay_s = 0.2, quantize = "mm-deg" }
[[runs]]
name = "saturated"
plant = { delay_periods = 2 }
controller = { adaptation = { enabled = true, start_s = 0.0 } }
[[runs]]
name = "plain"
"#;
    std::fs::write(dir.path().join("scenario.toml"), text).unwrap();
    let s = Scenario::from_toml_str(text, "kinds").unwrap();
    let runs = run_scenario(&s, dir.path()).unwrap();
    for r in &runs {
        output::write_csv(dir.path(), r).unwrap();
    }
    let saturated = runs.iter().find(|r| r.name == "saturated").unwrap().metrics.saturation_fraction();
    assert!(saturated > 0.5, "the saturated run: {saturated}");
    let refused = |name: &str| {
        let p = dir.path().join(format!("{name}.csv"));
        let out = p.with_extension("id.toml");
        let st = Command::new(bin("identify"))
            .arg(&p)
            .args(["--scenario", dir.path().join("scenario.toml").to_str().unwrap(), "--run", name, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(!st.status.success(), "{name}: {}", String::from_utf8_lossy(&st.stdout));
        assert!(!out.exists(), "{name}: no estimate is written");
        String::from_utf8_lossy(&st.stderr).to_string()
    };
    let e = refused("servo");
    println!("{e}");
    assert!(e.contains("the robot is a velocity servo") && e.contains("delay of 0.20 s"), "{e}");
    assert!(e.contains("predictor = \"servo\""), "the remedy is named: {e}");
    let e = refused("saturated");
    println!("{e}");
    assert!(e.contains("limit binding") && e.contains("periods ("), "{e}");
    // the plain run's log with every step jittered by up to +-4% and one 0.25 s stall
    let csv = std::fs::read_to_string(dir.path().join("plain.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let mut jittered = format!("{header}\n");
    for (k, line) in lines.enumerate() {
        let (t, rest) = line.split_once(',').unwrap();
        let mut t: f64 = t.parse().unwrap();
        t += 0.004 * ((k * 7919) % 21) as f64 / 10.0 - 0.004;
        if k >= 1500 {
            t += 0.15;
        }
        if k == 1500 {
            continue;
        }
        jittered += &format!("{t},{rest}\n");
    }
    std::fs::write(dir.path().join("jittered.csv"), jittered).unwrap();
    let st = Command::new(bin("identify")).arg(dir.path().join("jittered.csv")).output().unwrap();
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(st.status.success(), "{stdout}{}", String::from_utf8_lossy(&st.stderr));
    assert!(stdout.contains("resampled onto an even grid"), "{stdout}");
    println!("{stdout}");
}

/// The logs of a real-time run (the processes over iceoryx2, 30 s at 10 Hz: steps jittering with
/// the scheduler, the plant stopping the robot at the end while the controller still answers):
/// the controller's CSV, the plant's CSV and the recording are all accepted, the stop is left
/// out, and theta_1 and theta_4 come out within 3 standard deviations of the plant's, and within
/// 10% unless flagged as not pinned down.
#[test]
fn the_logs_of_a_real_time_run_are_accepted() {
    let _g = heavy();
    let dir = TempDir::new("identify-rt");
    let out = dir.path().join("out");
    let robot = system_tests::robot_id("identrt");
    let st = Command::new(bin("sim-system"))
        .args(["--robot", &robot, "--duration-s", "30", "--time-scale", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let truth = shared_types::params::preset("p3dx-laser").unwrap().theta.0;
    for log in ["controller.csv", "plant.csv", "recording"] {
        let p = out.join(log);
        let o = Command::new(bin("identify")).arg(&p).arg("--out").arg(dir.path().join(format!("{log}.toml"))).output();
        let o = o.unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        println!("{log}:\n{stdout}");
        assert!(o.status.success(), "{log}: {stdout}{}", String::from_utf8_lossy(&o.stderr));
        let stderr = String::from_utf8_lossy(&o.stderr);
        for i in [0, 3] {
            let line = stdout.lines().find(|l| l.trim().starts_with(&format!("theta_{} =", i + 1))).unwrap();
            let mut parts = line.split('=').nth(1).unwrap().split("+-").map(|x| x.trim().parse::<f64>().unwrap());
            let (v, sd) = (parts.next().unwrap(), parts.next().unwrap());
            let rel = (v - truth[i]).abs() / truth[i];
            // (plus the method's own floor: within 0.1% noise-free)
            assert!(
                (v - truth[i]).abs() <= 3.0 * sd + 1e-3 * truth[i],
                "{log}: theta_{} = {v} +- {sd} against {}",
                i + 1,
                truth[i]
            );
            let flagged = stderr.contains(&format!("theta_{} is not pinned down", i + 1));
            assert!(rel < 0.10 || flagged, "{log}: theta_{} {:.1}% off, not flagged", i + 1, 100.0 * rel);
        }
        if log != "plant.csv" {
            assert!(stdout.contains("brought to rest after the run"), "{log}: the stop is left out:\n{stdout}");
        }
    }
}

/// The author's eight at the robot's own limits (the P3-DX with laser, du_max 0.3 m/s^2) with
/// the author's measurement noise, seeds 1-10, 300 s: the controller passes the noise on to the
/// wheels, which really do meet their acceleration limit now and then (about a fifth of the
/// periods), but no log is refused as limit-bound; each is identified, or refused only for a
/// parameter it does not pin down, named. Without noise the same eight, its bound periods left
/// out of their windows, gives theta within 1%.
#[test]
fn noise_is_not_a_limit_on_the_authors_eight() {
    let _g = heavy();
    let dir = TempDir::new("identify-limits");
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/author-eight.toml")).unwrap();
    let mut text = base[..base.find("[[windows]]").unwrap()].replace("duration_s = 200.0", "duration_s = 300.0");
    text += "[[runs]]\nname = \"clean\"\n";
    for seed in 1..=10 {
        text += &format!("[[runs]]\nname = \"seed-{seed}\"\nplant = {{ noise = {{ seed = {seed} }} }}\n");
    }
    std::fs::write(dir.path().join("scenario.toml"), &text).unwrap();
    let s = Scenario::from_toml_str(&text, "limits").unwrap();
    for r in run_scenario(&s, dir.path()).unwrap() {
        output::write_csv(dir.path(), &r).unwrap();
    }
    let run = |name: &str| {
        let p = dir.path().join(format!("{name}.csv"));
        Command::new(bin("identify"))
            .arg(&p)
            .args(["--scenario", dir.path().join("scenario.toml").to_str().unwrap(), "--run", name, "--out"])
            .arg(p.with_extension("id.toml"))
            .output()
            .unwrap()
    };
    let clean = run("clean");
    let said = String::from_utf8_lossy(&clean.stdout).to_string();
    assert!(clean.status.success(), "{said}{}", String::from_utf8_lossy(&clean.stderr));
    let left_out: usize = said
        .lines()
        .find_map(|l| l.trim().split_once(" of ").filter(|_| l.contains("left out")))
        .and_then(|(k, _)| k.parse().ok())
        .expect("the bound periods are counted");
    assert!(left_out > 100, "the eight meets the limits without noise too: {said}");
    let truth = shared_types::params::preset("p3dx-laser").unwrap().theta.0;
    let snippet: toml::Table =
        toml::from_str(&std::fs::read_to_string(dir.path().join("clean.id.toml")).unwrap()).unwrap();
    let theta: Vec<f64> =
        snippet["initial_estimate"]["values"].as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect();
    for i in 0..6 {
        let tol = 0.01 * truth[i].abs().max(0.01);
        assert!((theta[i] - truth[i]).abs() <= tol, "theta_{} {} vs {}: {said}", i + 1, theta[i], truth[i]);
    }
    let mut identified = 0;
    for seed in 1..=10 {
        let o = run(&format!("seed-{seed}"));
        let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        println!(
            "seed {seed}: {}",
            out.lines()
                .chain(err.lines())
                .filter(|l| l.contains("left out") || l.contains("error:"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        assert!(!err.contains("limit binding"), "seed {seed} refused as limit-bound: {err}");
        if o.status.success() {
            identified += 1;
            // what is not flagged holds the truth within 3 of its standard deviations (the
            // screen's own uncertainty among them: what the margin moves)
            for (i, truth) in truth.iter().enumerate() {
                let line = out.lines().find(|l| l.trim().starts_with(&format!("theta_{} =", i + 1))).unwrap();
                let (v, sd) = line.split_once('=').unwrap().1.split_once("+-").unwrap();
                let (v, sd): (f64, f64) = (v.trim().parse().unwrap(), sd.trim().parse().unwrap());
                let flagged = err.contains(&format!("theta_{} is not pinned down", i + 1));
                let z = (v - truth).abs() / sd;
                assert!(flagged || z <= 3.0, "seed {seed}: theta_{} = {v} +- {sd} vs {truth} ({z:.1} SD)", i + 1);
            }
        } else {
            assert!(err.contains("too poorly excited") && err.contains("theta_"), "seed {seed}: {err}");
        }
    }
    assert!(identified >= 8, "{identified} of 10 noisy logs identified");
}

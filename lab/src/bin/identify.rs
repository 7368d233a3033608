//! `identify LOG.csv|RECORDING [--out FILE]`: estimates theta_1..theta_6 of eq. (1) and the
//! command-to-motion delay from a log of `experiment`, `controller run --log` or
//! `plant-sim run --log`, prints them with their standard deviations and the fit residual, and
//! writes a TOML snippet for a scenario's `initial_estimate`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use lab::identify::{identify, Identified, Options, Signals};

/// Identifies the robot's eq. (1) parameters theta_1..theta_6 and its command-to-motion delay
/// from a log (least squares on window-integrated equations; delay by search).
#[derive(Parser, Debug)]
#[command(name = "identify", version)]
struct Args {
    /// The CSV log: needs columns t, u_ref, w_ref and u, w (or u_meas, w_meas, preferred: what the
    /// controller measured), every control period. Or a recording (its folder, or one .rec
    /// file): the answered states with their commands.
    log: PathBuf,
    /// Where to write the TOML snippet. Default: LOG with extension .theta.toml.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Window of the integrated equations [s] (longer averages more noise).
    #[arg(long, default_value_t = 2.0)]
    window_s: f64,
    /// Largest command-to-motion delay searched [s].
    #[arg(long, default_value_t = 1.0)]
    max_delay_s: f64,
    /// A known command-to-motion delay [s] (no search).
    #[arg(long)]
    delay_s: Option<f64>,
    /// The scenario the log is a run of: its limits (windows where one binds are dropped) and
    /// its duration (the stop after it is left out). A recording names its own; without either,
    /// the Pioneer's limits and the whole log.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// With --scenario: the run (default: the first).
    #[arg(long)]
    run: Option<String>,
    /// Leave out the rows after this time [s] (default: the scenario's duration, if known).
    #[arg(long)]
    until_s: Option<f64>,
}

/// What the log's scenario says: the robot's limits and the run's duration.
struct Context {
    limits: shared_types::config::Limits,
    duration_s: Option<f64>,
    origin: String,
}

impl Context {
    fn of(scenario: &shared_types::config::Scenario, run: Option<&str>, origin: String) -> Result<Context, String> {
        let r = scenario.run_named(run).map_err(|e| format!("{origin}: {e}"))?;
        let limits = r.controller.limits.unwrap_or(r.plant.limits);
        Ok(Context { limits, duration_s: Some(scenario.duration_s), origin })
    }
}

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("identify")) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("identify", e),
    }
}

/// Reads the columns identification needs; errors name the file, line and column.
fn read_signals(path: &Path) -> Result<Signals, String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let header = r.headers().map_err(|e| format!("{}: bad header: {e}", path.display()))?.clone();
    let col = |names: &[&str]| {
        names.iter().find_map(|n| header.iter().position(|h| h.trim() == *n)).ok_or_else(|| {
            format!(
                "{}: no column {} in the header ({})",
                path.display(),
                names.join(" or "),
                header.iter().collect::<Vec<_>>().join(",")
            )
        })
    };
    let idx = [col(&["t"])?, col(&["u_meas", "u"])?, col(&["w_meas", "w"])?, col(&["u_ref"])?, col(&["w_ref"])?];
    let mut s = Signals::default();
    for (row, rec) in r.records().enumerate() {
        let line = row + 2;
        let rec = rec.map_err(|e| format!("{}:{line}: {e}", path.display()))?;
        let mut v = [0.0; 5];
        for (k, &i) in idx.iter().enumerate() {
            let field = rec.get(i).unwrap_or("");
            v[k] = field.trim().parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                format!("{}:{line}: column {}: {field:?} is not a finite number", path.display(), &header[i])
            })?;
        }
        s.t.push(v[0]);
        s.u.push(v[1]);
        s.w.push(v[2]);
        s.u_ref.push(v[3]);
        s.w_ref.push(v[4]);
    }
    Ok(s)
}

fn snippet(log: &Path, id: &Identified) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "# identified by `identify` from {}", log.display());
    let _ = writeln!(t, "# command-to-motion delay {:.2} s (robust law: delay_s = {:.2})", id.delay_s, id.delay_s);
    let _ = writeln!(t, "# standard deviations: [{}]", id.std.map(|s| format!("{s:.2e}")).join(", "));
    let _ = writeln!(
        t,
        "# residual: u row {:.2e} (of {:.2e}), w row {:.2e} (of {:.2e})",
        id.u_row.rms, id.u_row.rms_lhs, id.w_row.rms, id.w_row.rms_lhs
    );
    for &i in &id.not_pinned {
        let _ = writeln!(
            t,
            "# theta_{} is NOT pinned down by this log ({:.4} +- {:.4}): prefer a preset's value for it",
            i + 1,
            id.theta[i],
            id.std[i]
        );
    }
    let _ = writeln!(t, "initial_estimate = {{ values = [{}] }}", id.theta.map(|v| format!("{v:.6}")).join(", "));
    t
}

/// The signals of a recording: every state the controller answered, with its command; and what
/// its header's scenario says.
fn recording_signals(path: &Path) -> Result<(Signals, Option<Context>), String> {
    use recorder::record::Record;
    let rec = recorder::reader::read(path)?;
    let h = rec.header_of(path)?;
    let origin = format!("{} (the scenario in its header)", path.display());
    let scenario = if h.scenario_toml.is_empty() {
        Ok(shared_types::config::Scenario::default())
    } else {
        shared_types::config::Scenario::from_toml_str(&h.scenario_toml, &origin).map_err(|e| e.to_string())
    };
    // a header whose scenario no longer parses (an older version's keys) leaves the defaults
    let context =
        scenario.ok().and_then(|sc| Context::of(&sc, Some(h.run.as_str()).filter(|r| !r.is_empty()), origin).ok());
    let mut states = std::collections::HashMap::new();
    let mut answered = std::collections::HashSet::new();
    let mut s = Signals::default();
    for r in &rec.records {
        match r {
            Record::State { msg, .. } => {
                states.insert(msg.seq, *msg);
            }
            Record::Command { msg: c, .. } => {
                let Some(st) = states.get(&c.state_seq) else { continue };
                // the first command per state is its answer (a later one is a stop)
                if !answered.insert((st.epoch, st.seq)) || ![st.u, st.w, c.u_ref, c.w_ref].iter().all(|v| v.is_finite())
                {
                    continue;
                }
                s.t.push(st.timestamp_ns.saturating_sub(st.session_start_ns) as f64 * 1e-9);
                s.u.push(st.u);
                s.w.push(st.w);
                s.u_ref.push(c.u_ref);
                s.w_ref.push(c.w_ref);
            }
            _ => {}
        }
    }
    if s.t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!(
            "{}: the states' times are not increasing (several sessions?): identify one run",
            path.display()
        ));
    }
    Ok((s, context))
}

/// `s` without its rows after `until_s`.
fn cut(s: &mut Signals, until_s: f64) -> usize {
    let keep = s.t.iter().take_while(|t| **t <= until_s + 1e-9).count();
    let cut = s.t.len() - keep;
    s.truncate(keep);
    cut
}

fn run(args: Args) -> Result<(), String> {
    let is_recording = args.log.is_dir() || args.log.extension().is_some_and(|e| e == "rec");
    let (mut signals, from_header) =
        if is_recording { recording_signals(&args.log)? } else { (read_signals(&args.log)?, None) };
    let context = match &args.scenario {
        Some(p) => {
            let sc = shared_types::config::Scenario::load(p).map_err(|e| e.to_string())?;
            Some(Context::of(&sc, args.run.as_deref(), p.display().to_string())?)
        }
        None => from_header,
    };
    let limits = context.as_ref().map_or_else(Default::default, |c| c.limits);
    match &context {
        Some(c) => println!(
            "limits from {}: u_max {} m/s, w_max {} rad/s, du_max {} m/s^2, dw_max {} rad/s^2",
            c.origin, limits.u_max, limits.w_max, limits.du_max, limits.dw_max
        ),
        None => println!(
            "limits: the Pioneer's defaults (u_max {} m/s, w_max {} rad/s, du_max {} m/s^2, dw_max {} rad/s^2; \
             --scenario gives the run's)",
            limits.u_max, limits.w_max, limits.du_max, limits.dw_max
        ),
    }
    if let Some(until) = args.until_s.or(context.as_ref().and_then(|c| c.duration_s)) {
        let n = cut(&mut signals, until);
        if n > 0 {
            println!("left out the {n} rows after {until} s (the stop after the run)");
        }
    }
    let opt = Options { window_s: args.window_s, max_delay_s: args.max_delay_s, delay_s: args.delay_s, limits };
    let id = identify(&signals, &opt).map_err(|e| format!("{}: {e}", args.log.display()))?;
    println!("identified from {} ({} rows, period {:.4} s)", args.log.display(), signals.t.len(), id.period_s);
    if id.stop_rows > 0 {
        println!(
            "  left out the last {} rows: the robot brought to rest after the run while the log still shows commands",
            id.stop_rows
        );
    }
    if let Some(j) = id.resampled {
        println!("  resampled onto an even grid of {:.4} s (the steps jittered by up to {:.4} s)", id.period_s, j);
    }
    for i in 0..6 {
        println!("  theta_{} = {:>10.6} +- {:.6}", i + 1, id.theta[i], id.std[i]);
    }
    println!("  command-to-motion delay {:.2} s", id.delay_s);
    for (name, r) in [("u", &id.u_row), ("w", &id.w_row)] {
        println!(
            "  {name} row: residual RMS {:.3e} of {:.3e} ({:.2}%), {} windows, {} dropped as outliers",
            r.rms,
            r.rms_lhs,
            100.0 * r.rms / r.rms_lhs,
            r.used,
            r.dropped
        );
    }
    let (bound, periods) = id.bound_periods;
    println!("  {bound} of {periods} periods left out before the fit: a limit bound in them");
    let servo = id.servo.map_or(String::new(), |s| format!(" (a velocity servo's: {:.2}%)", 100.0 * s.error()));
    println!("  output error {:.2}%{servo}", 100.0 * id.output_error);
    for w in &id.warnings {
        eprintln!("identify: warning: {w}");
    }
    let out = args.out.unwrap_or_else(|| args.log.with_extension("theta.toml"));
    let text = snippet(&args.log, &id);
    std::fs::write(&out, &text).map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    print!("{text}");
    println!("  written to {}", out.display());
    Ok(())
}

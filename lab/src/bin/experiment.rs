//! `experiment [SCENARIO.toml] [--out DIR]`: runs every run of a scenario in process and writes
//! one CSV per run, `summary.json` and PNG plots into DIR.
//!
//! `experiment [SCENARIO.toml] --from-log controller.csv [--run R] [--until-s T] --out DIR`
//! reads a controller process's log instead, as a run of the scenario, and prints its headline
//! (the mean distance error in the scenario's windows) and writes its plots: `sim-system` ends
//! with it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use lab::experiment::{from_log, headline, output, plot, run_scenario};
use shared_types::config::Scenario;

/// Runs a tracking scenario (plant + controller, in process, deterministic) and writes its logs,
/// summary and plots.
#[derive(Parser, Debug)]
#[command(name = "experiment", version)]
struct Args {
    /// Scenario file (TOML). Without one, the built-in default runs: the author's adaptive
    /// example on the eight (same as scenarios/author-eight.toml).
    scenario: Option<PathBuf>,
    /// Output folder (created if missing). Default: out/<scenario name>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// Read this controller log (`controller run --log`) as a run of the scenario, print its
    /// headline and write its plots, instead of running the scenario.
    #[arg(long)]
    from_log: Option<PathBuf>,
    /// With --from-log: the scenario's run the log is of (default: the first).
    #[arg(long, requires = "from_log")]
    run: Option<String>,
    /// With --from-log: the plant's log of the same run (`plant-sim run --log`): the headline
    /// then says whether every period was answered in time (the processes ran the in-process
    /// runner's closed loop), or how many were disturbed, and exits 5 if any was.
    #[arg(long, requires = "from_log")]
    plant_log: Option<PathBuf>,
    /// With --from-log: the trajectory time [s] the run ended at (later steps answered a robot
    /// braking to rest). Default: the scenario's duration.
    #[arg(long, requires = "from_log", value_parser = runtime::cli::positive_seconds)]
    until_s: Option<f64>,
}

/// Exit code: the run was disturbed (the headline is not the in-process runner's).
const EXIT_DISTURBED: u8 = 5;

fn main() -> ExitCode {
    match run(runtime::cli::parse::<Args>("experiment")) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(EXIT_DISTURBED),
        Err(e) => runtime::cli::fail("experiment", e),
    }
}

/// Runs; false when the run read back was disturbed.
fn run(args: Args) -> Result<bool, Box<dyn std::error::Error>> {
    let (scenario, base_dir) = match &args.scenario {
        Some(p) => (Scenario::load(p)?, p.parent().unwrap_or(Path::new(".")).to_path_buf()),
        None => (Scenario::default(), PathBuf::from(".")),
    };
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    if let Some(log) = &args.from_log {
        return report(&args, &scenario, log, &out);
    }

    let results = run_scenario(&scenario, &base_dir)?;
    let summary = output::Summary::new(&scenario, &results);
    for r in &results {
        output::write_csv(&out, r)?;
    }
    output::write_summary(&out, &summary)?;
    if !args.no_plots {
        plot::write_all(&out, &scenario, &results)?;
    }

    println!("scenario {} -> {}", scenario.name, out.display());
    for r in &summary.runs {
        let windows: Vec<String> = r
            .windows
            .iter()
            .map(|w| format!("[{:.0}-{:.0} s] {:.4} m", w.from_s, w.to_s, w.mean_dist_error_m))
            .collect();
        println!(
            "  {:<16} mean {:.4} m  max {:.4} m  IAE {:.3}  {}  ({:.2} s wall)",
            r.name,
            r.mean_dist_error_m,
            r.max_dist_error_m,
            r.iae,
            windows.join("  "),
            r.wall_time_s
        );
    }
    println!("  summary: {}", out.join("summary.json").display());
    if !args.no_plots {
        println!("  plots:   {}", out.join("*.png").display());
    }
    Ok(true)
}

/// `--from-log`: the headline and the plots of a controller process's log; false when the
/// plant's log shows disturbed periods.
fn report(args: &Args, scenario: &Scenario, log: &Path, out: &Path) -> Result<bool, Box<dyn std::error::Error>> {
    let run = scenario.run_named(args.run.as_deref())?;
    let until = args.until_s.unwrap_or(scenario.duration_s);
    let result = from_log::controller_log(log, scenario, &run, until)?;
    println!("{}", headline::headline(scenario, &result));
    let mut clean = true;
    if let Some(p) = &args.plant_log {
        let (bad, all) = from_log::disturbed_periods(p, until)?;
        clean = bad == 0;
        if clean {
            println!("  all {all} periods answered in time: the in-process runner's closed loop");
        } else {
            println!(
                "  {bad} of {all} periods disturbed (the robot acted on a late or stale command): not the in-process runner's figures"
            );
        }
    }
    if !args.no_plots {
        for f in plot::write_all(out, scenario, std::slice::from_ref(&result))? {
            println!("  plot: {}", f.display());
        }
    }
    Ok(clean)
}

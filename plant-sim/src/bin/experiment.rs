//! `experiment [SCENARIO.toml] [--out DIR]`: runs every run of a scenario in process and writes
//! one CSV per run, `summary.json` and PNG plots into DIR.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use plant_sim::experiment::{output, plot, run_scenario};
use shared_types::config::Scenario;

/// Runs a tracking scenario (plant + controller, in process, deterministic) and writes its logs,
/// summary and plots.
#[derive(Parser, Debug)]
#[command(version)]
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
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => runtime::cli::fail("experiment", e),
    }
}

fn run(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    let (scenario, base_dir) = match &args.scenario {
        Some(p) => (Scenario::load(p)?, p.parent().unwrap_or(Path::new(".")).to_path_buf()),
        None => (Scenario::default(), PathBuf::from(".")),
    };
    let out = args.out.unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;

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
    Ok(())
}

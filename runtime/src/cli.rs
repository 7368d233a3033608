//! Command-line pieces every process shares: which robot, which scenario, which run, log format.

use std::path::{Path, PathBuf};

use shared_types::config::{ResolvedRun, Scenario};
use shared_types::ConfigError;

/// Options common to the `run` subcommands.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Robot id: names the iceoryx2 services (`<robot>/state`, `<robot>/cmd`, ...).
    #[arg(long, default_value = "pioneer")]
    pub robot: String,
    /// Scenario file (TOML). Without one: the built-in default, the P3-DX with laser tracking
    /// the author's eight (scenarios/author-eight.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which run of the scenario to use (default: the first).
    #[arg(long)]
    pub run: Option<String>,
    /// Log JSON lines instead of human-readable text.
    #[arg(long)]
    pub json: bool,
}

/// A loaded scenario with the chosen run.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The whole scenario.
    pub scenario: Scenario,
    /// The chosen run.
    pub run: ResolvedRun,
    /// Folder that relative paths in the scenario are resolved against.
    pub base_dir: PathBuf,
}

impl CommonArgs {
    /// Loads and validates the scenario and picks the run.
    pub fn load(&self) -> Result<Loaded, ConfigError> {
        let (scenario, base_dir) = match &self.config {
            Some(p) => (Scenario::load(p)?, p.parent().unwrap_or(Path::new(".")).to_path_buf()),
            None => (Scenario::default(), PathBuf::from(".")),
        };
        let run = scenario.run_named(self.run.as_deref())?;
        Ok(Loaded { scenario, run, base_dir })
    }
}

/// Parses milliseconds from a flag into seconds, rejecting non-finite or non-positive values.
pub fn positive_ms(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v / 1e3)
    } else {
        Err(format!("`{s}` must be a positive number of milliseconds"))
    }
}

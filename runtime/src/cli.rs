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
    /// the author's eight (scenarios/author-eight.toml), or with --deploy the deploy profile.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Without --config: the built-in deploy profile (scenarios/deploy.toml: idle at start,
    /// missions tracked to the centimetre) instead of the paper's example.
    #[arg(long, conflicts_with = "config")]
    pub deploy: bool,
    /// Which run of the scenario to use (default: the first).
    #[arg(long)]
    pub run: Option<String>,
    /// Log JSON lines instead of human-readable text.
    #[arg(long)]
    pub json: bool,
    /// Set a scenario key, as the file would: `--set controller.adaptation.law=robust`
    /// (repeatable; validated like the file).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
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
            Some(p) if !self.set.is_empty() => {
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Io { path: p.clone(), source })?;
                let origin = p.display().to_string();
                let s = shared_types::config::overrides::scenario_with(Some(&text), &self.set, &origin)?;
                (s, p.parent().unwrap_or(Path::new(".")).to_path_buf())
            }
            Some(p) => (Scenario::load(p)?, p.parent().unwrap_or(Path::new(".")).to_path_buf()),
            None if self.deploy => {
                let text = shared_types::config::DEPLOY_TOML;
                let s = shared_types::config::overrides::scenario_with(Some(text), &self.set, "the deploy profile")?;
                (s, PathBuf::from("."))
            }
            None if !self.set.is_empty() => (
                shared_types::config::overrides::scenario_with(None, &self.set, "the built-in scenario")?,
                PathBuf::from("."),
            ),
            None => (Scenario::default(), PathBuf::from(".")),
        };
        let run = scenario.run_named(self.run.as_deref())?;
        Ok(Loaded { scenario, run, base_dir })
    }
}

/// Parses a duration in seconds from a flag, rejecting non-finite or non-positive values.
pub fn positive_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("`{s}` must be a finite, positive number of seconds"))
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

/// The exit codes every binary uses (the README's table).
///
/// 0: done. 1 ([`EXIT_PEER`]): a child or a peer died (a launcher's child, the robot side under
/// a supervisor). 2 ([`EXIT_ERROR`]): bad input, or refused at start (a flag, a file, a robot id
/// whose role is taken). 3 ([`EXIT_UNREACHABLE`]): the robot (or the controller, for a client)
/// did not answer in time. 70 ([`EXIT_STUCK`]): the loop was stuck after a stop request.
pub const EXIT_ERROR: u8 = 2;
/// A child or a peer died.
pub const EXIT_PEER: u8 = 1;
/// The robot (or the controller) did not answer in time.
pub const EXIT_UNREACHABLE: u8 = 3;
/// The loop was stuck after a stop request (`loop_watch`).
pub const EXIT_STUCK: u8 = 70;

/// Reports `e` in the one error style of every binary, `<binary>: error: <what>`, and returns
/// the error exit code.
pub fn fail(binary: &str, e: impl std::fmt::Display) -> std::process::ExitCode {
    eprintln!("{binary}: error: {e}");
    std::process::ExitCode::from(EXIT_ERROR)
}

/// Parses the command line of `binary`; a bad one is reported in the one error style
/// (`<binary>: error: ...`, one line, with clap's usage hint after it) with exit code 2;
/// `--help` and `--version` print and exit 0.
pub fn parse<C: clap::Parser>(binary: &str) -> C {
    match C::try_parse() {
        Ok(c) => c,
        Err(e) => std::process::exit(clap_exit(binary, &e)),
    }
}

/// Reports a clap error in the one style; the exit code.
fn clap_exit(binary: &str, e: &clap::Error) -> i32 {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            0
        }
        _ => {
            let text = e.render().to_string();
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            let first = lines.next().unwrap_or("invalid command line");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            eprintln!("{binary}: error: {first}");
            for l in lines.filter(|l| l.starts_with("Usage:") || l.starts_with("For more information")) {
                eprintln!("  {l}");
            }
            EXIT_ERROR as i32
        }
    }
}

/// [`parse`]'s reporting for a binary that parses itself: the exit code as an `ExitCode`.
pub fn clap_error(binary: &str, e: clap::Error) -> std::process::ExitCode {
    std::process::ExitCode::from(clap_exit(binary, &e) as u8)
}

/// Default safety timeouts in periods: a command (or state) older than this stops the robot.
/// 2.5 periods tolerate two lost messages and keep kill-to-stop under 3 periods whatever the
/// phase of the kill.
pub const TIMEOUT_PERIODS: f64 = 2.5;

/// The timeout `flag` [s] (else `config`, else [`TIMEOUT_PERIODS`] periods); one shorter than
/// two periods would fire between two healthy messages and is rejected, naming `name`.
pub fn safety_timeout(name: &str, flag: Option<f64>, config: Option<f64>, period_s: f64) -> Result<f64, String> {
    let t = flag.or(config).unwrap_or(TIMEOUT_PERIODS * period_s);
    if !t.is_finite() || t < 2.0 * period_s - 1e-12 {
        return Err(format!(
            "{name} = {} ms is invalid: must be at least two periods ({} ms), or messages that arrive on time would stop the robot",
            fmt_ms(t),
            fmt_ms(2.0 * period_s)
        ));
    }
    Ok(t)
}

/// Milliseconds from seconds as a number with at most 3 decimals (a log field without float
/// noise: 300, not 300.00000000000006).
pub fn ms(s: f64) -> f64 {
    (s * 1e6).round() / 1e3
}

/// Milliseconds from seconds, with at most 3 decimals and no float noise (300, 0.5, 12.345).
pub fn fmt_ms(s: f64) -> String {
    let ms = (s * 1e6).round() / 1e3;
    format!("{ms}")
}

/// The most robots one launcher or recorder runs (`--robots`).
pub const MAX_ROBOTS: u32 = 256;

/// The robot ids of a fleet: `<robot>-0` .. `<robot>-<n-1>` with `--robots n`, else `robot`
/// alone. Each is checked as a service name; the error names the flag.
pub fn fleet_ids(robot: &str, robots: Option<u32>) -> Result<Vec<String>, String> {
    let ids = match robots {
        None => vec![robot.to_string()],
        Some(n) if (1..=MAX_ROBOTS).contains(&n) => (0..n).map(|i| format!("{robot}-{i}")).collect(),
        Some(n) => return Err(format!("--robots {n}: must be within [1, {MAX_ROBOTS}]")),
    };
    for id in &ids {
        crate::bus::ServiceNames::for_robot(id).map_err(|e| format!("--robot {robot}: {e}"))?;
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_follow_the_period_and_short_ones_are_refused() {
        assert_eq!(safety_timeout("--t", None, None, 0.1), Ok(0.25));
        assert_eq!(safety_timeout("--t", None, None, 0.001), Ok(0.0025));
        assert_eq!(safety_timeout("--t", Some(0.3), Some(0.5), 0.1), Ok(0.3));
        let e = safety_timeout("--command-timeout-ms", Some(0.05), None, 0.1).unwrap_err();
        assert!(e.contains("--command-timeout-ms = 50 ms") && e.contains("two periods (200 ms)"), "{e}");
        assert_eq!(fmt_ms(0.30000000000000004), "300");
    }

    #[test]
    fn a_fleet_is_named_after_its_robot_and_bounded() {
        assert_eq!(fleet_ids("p", None).unwrap(), ["p"]);
        assert_eq!(fleet_ids("p", Some(3)).unwrap(), ["p-0", "p-1", "p-2"]);
        assert!(fleet_ids("p", Some(0)).unwrap_err().contains("--robots 0"));
        assert!(fleet_ids("p", Some(MAX_ROBOTS + 1)).unwrap_err().contains("--robots"));
        assert!(fleet_ids("a b", Some(2)).unwrap_err().contains("--robot a b"));
    }
}

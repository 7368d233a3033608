//! PNG plots like the paper's figures (placeholder while the plotting module is written).
use super::output::OutputError;
use super::RunResult;
use shared_types::config::Scenario;
use std::path::Path;
/// Writes all plots.
pub fn write_all(_dir: &Path, _s: &Scenario, _r: &[RunResult]) -> Result<(), OutputError> {
    Ok(())
}

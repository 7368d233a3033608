//! The laboratory: what is run and measured about the controller, outside any process.
//!
//! - [`experiment`]: the in-process runner (plant and controller in lock-step, deterministic),
//!   its metrics, CSV/JSON output and plots, and a controller process's log read back as a run.
//! - [`identify`]: eq. (1) and the command-to-motion delay identified from a log.
//!
//! It depends on the libraries of the controller and the plant (their cores), never on the
//! processes or the bus.

pub mod experiment;
pub mod identify;

//! The controller's per-step record (telemetry as CSV). Column names match the experiment
//! runner's where they mean the same thing.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use shared_types::{Telemetry, VelocityCommand};

/// Header of the telemetry log.
pub const HEADER: &str = "t,state_seq,x_d,y_d,x,y,dist_error,u_c,w_c,u_ref,w_ref,theta_hat_1,theta_hat_2,theta_hat_3,theta_hat_4,theta_hat_5,theta_hat_6,compute_ns,u,w,flags";

/// A buffered CSV file, flushed on close.
pub struct TelemetryLog(BufWriter<File>);

impl TelemetryLog {
    /// Creates the file and writes the header.
    pub fn create(path: &Path) -> Result<Self, String> {
        let f = File::create(path).map_err(|e| format!("cannot create log {}: {e}", path.display()))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        writeln!(w, "{HEADER}").map_err(|e| format!("cannot write log {}: {e}", path.display()))?;
        Ok(Self(w))
    }

    /// One row (formatting goes straight into the buffer: no allocation).
    pub fn row(&mut self, t: &Telemetry, c: &VelocityCommand) -> Result<(), String> {
        let th = &t.theta_hat;
        writeln!(
            self.0,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            t.t,
            t.state_seq,
            t.h_d[0],
            t.h_d[1],
            t.h[0],
            t.h[1],
            t.dist_error,
            t.v_c[0],
            t.v_c[1],
            c.u_ref,
            c.w_ref,
            th[0],
            th[1],
            th[2],
            th[3],
            th[4],
            th[5],
            t.compute_ns,
            // the measured velocities: v = v_c - v~
            t.v_c[0] - t.v_tilde[0],
            t.v_c[1] - t.v_tilde[1],
            t.flags
        )
        .map_err(|e| format!("cannot write log: {e}"))
    }

    /// Pushes buffered rows to the file (about once a second: a killed process loses at most that).
    pub fn flush(&mut self) -> Result<(), String> {
        self.0.flush().map_err(|e| format!("cannot flush log: {e}"))
    }

    /// Flushes to disk.
    pub fn close(mut self) -> Result<(), String> {
        self.0.flush().map_err(|e| format!("cannot flush log: {e}"))
    }
}

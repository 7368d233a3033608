//! The per-period record of the simulated robot: true state and the command applied over the
//! following period. Columns share names with the experiment runner's CSV so that the two can be
//! compared column by column (bit for bit in lock-step).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::ModelState;
use shared_types::VelocityCommand;

/// Header of the plant log.
/// `mono_ns` is the CLOCK_MONOTONIC time [ns] from which the row's command acts on the wheels
/// (the simulated time in lock-step), so that other processes can time events against it.
/// `latency_us` is the state-to-command latency of the state's answer [us], empty when it was
/// not answered within its period (and on the second row of a stretch whose command went stale).
pub const HEADER: [&str; 12] =
    ["t", "state_seq", "x", "y", "psi", "u", "w", "u_ref", "w_ref", "cmd_state_seq", "mono_ns", "latency_us"];

fn fmt<'a>(buf: &'a mut [u8; 40], args: std::fmt::Arguments) -> &'a [u8] {
    use std::io::Write;
    let mut cursor = std::io::Cursor::new(&mut buf[..]);
    // 40 bytes hold any f64 or u64 in shortest round-trip form
    let _ = cursor.write_fmt(args);
    let n = cursor.position() as usize;
    &buf[..n]
}

/// A CSV file written row by row through a buffer, flushed on close.
pub struct StateLog {
    w: csv::Writer<BufWriter<File>>,
    a: f64,
}

impl StateLog {
    /// Creates the file; `a` places the point of interest (x, y columns are h, as in the runner).
    pub fn create(path: &Path, a: f64) -> Result<Self, String> {
        let f = File::create(path).map_err(|e| format!("cannot create log {}: {e}", path.display()))?;
        let mut w = csv::Writer::from_writer(BufWriter::with_capacity(1 << 16, f));
        w.write_record(HEADER).map_err(|e| format!("cannot write log {}: {e}", path.display()))?;
        Ok(Self { w, a })
    }

    /// One row: time `t` [s], the measured state's sequence number, the true state, the command,
    /// and the monotonic time `mono_ns` from which the command acts.
    pub fn row(
        &mut self,
        t: f64,
        seq: u64,
        s: &ModelState,
        cmd: &VelocityCommand,
        mono_ns: u64,
        latency_ns: Option<u64>,
    ) -> Result<(), String> {
        let (x, y) = (s[0] + self.a * s[2].cos(), s[1] + self.a * s[2].sin());
        let floats = [t, f64::NAN, x, y, s[2], s[3], s[4], cmd.u_ref, cmd.w_ref];
        // formatted into a stack buffer: the loop that calls this does not allocate
        let mut buf = [0u8; 40];
        for (i, v) in floats.iter().enumerate() {
            // Debug is the shortest round-trip form with an exponent (1e308, 5e-324), which fits
            let text = if i == 1 { fmt(&mut buf, format_args!("{seq}")) } else { fmt(&mut buf, format_args!("{v:?}")) };
            self.w.write_field(text).map_err(|e| format!("cannot write log: {e}"))?;
        }
        let text = fmt(&mut buf, format_args!("{}", cmd.state_seq));
        self.w.write_field(text).map_err(|e| format!("cannot write log: {e}"))?;
        let text = fmt(&mut buf, format_args!("{mono_ns}"));
        self.w.write_field(text).map_err(|e| format!("cannot write log: {e}"))?;
        let text = match latency_ns {
            Some(ns) => fmt(&mut buf, format_args!("{:.1}", ns as f64 / 1e3)),
            None => &[],
        };
        self.w.write_field(text).map_err(|e| format!("cannot write log: {e}"))?;
        self.w.write_record(None::<&[u8]>).map_err(|e| format!("cannot write log: {e}"))
    }

    /// Pushes buffered rows to the file (called about once a second, so that the log of a
    /// running or killed process lags by at most that).
    pub fn flush(&mut self) -> Result<(), String> {
        self.w.flush().map_err(|e| format!("cannot flush log: {e}"))
    }

    /// Flushes everything to disk.
    pub fn close(mut self) -> Result<(), String> {
        self.w.flush().map_err(|e| format!("cannot flush log: {e}"))
    }
}

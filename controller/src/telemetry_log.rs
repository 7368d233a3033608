//! The controller's per-step record (`controller run --log`: telemetry as CSV). Column names
//! match the experiment runner's where they mean the same thing; the lab reads the log back by
//! these names ([`COLUMNS`]). A restarted controller appends to its log (a crash and a restart
//! keep the whole mission in one file); a file with other columns is refused, not overwritten.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use shared_types::{Telemetry, VelocityCommand};

/// The columns of the telemetry log, in order.
pub const COLUMNS: [&str; 21] = [
    "t",
    "state_seq",
    "x_d",
    "y_d",
    "x",
    "y",
    "dist_error",
    "u_c",
    "w_c",
    "u_ref",
    "w_ref",
    "theta_hat_1",
    "theta_hat_2",
    "theta_hat_3",
    "theta_hat_4",
    "theta_hat_5",
    "theta_hat_6",
    "compute_ns",
    "u",
    "w",
    "flags",
];

/// A buffered CSV file, flushed on close.
pub struct TelemetryLog(BufWriter<File>);

impl TelemetryLog {
    /// Opens the log at `path` for appending, creating it with its header when it is new or
    /// empty. An existing log with another header is refused (naming the file), not overwritten.
    pub fn create(path: &Path) -> Result<Self, String> {
        let header = COLUMNS.join(",");
        let existing = match std::fs::read(path) {
            Ok(bytes) => Some(bytes),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(format!("cannot read log {}: {e}", path.display())),
        };
        let fresh = existing.as_ref().is_none_or(|b| b.is_empty());
        if let Some(bytes) = existing.as_ref().filter(|b| !b.is_empty()) {
            let first = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
            if first != header.as_bytes() {
                return Err(format!(
                    "log {} exists with other columns (not a controller log of this version): choose another --log or move it away",
                    path.display()
                ));
            }
        }
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| format!("cannot open log {}: {e}", path.display()))?;
        let mut w = BufWriter::with_capacity(1 << 16, f);
        if fresh {
            writeln!(w, "{header}").map_err(|e| format!("cannot write log {}: {e}", path.display()))?;
        } else if existing.is_some_and(|b| !b.ends_with(b"\n")) {
            // a killed controller may have left half a row: end it, so the next row is whole
            writeln!(w).map_err(|e| format!("cannot write log {}: {e}", path.display()))?;
        }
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

/// One row of a telemetry log, read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Trajectory time [s].
    pub t: f64,
    /// The state answered.
    pub state_seq: u64,
    /// h_d [m].
    pub h_d: [f64; 2],
    /// h as measured [m].
    pub h: [f64; 2],
    /// ||h_d - h|| [m].
    pub dist_error: f64,
    /// v_c of eq. (4).
    pub v_c: [f64; 2],
    /// The command sent.
    pub v_ref: [f64; 2],
    /// theta^ after the step.
    pub theta_hat: [f64; 6],
    /// The step's compute time [ns].
    pub compute_ns: u64,
    /// The measured velocities (u, w).
    pub v: [f64; 2],
    /// Telemetry flags.
    pub flags: u32,
}

/// Reads a telemetry log (`controller run --log`). Errors name the file, the line and the
/// column.
pub fn read(path: &Path) -> Result<Vec<Row>, String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let headers = r.headers().map_err(|e| format!("{}: {e}", path.display()))?.clone();
    if headers.iter().ne(COLUMNS.iter().copied()) {
        return Err(format!("{}: not a controller log (columns {})", path.display(), COLUMNS.join(",")));
    }
    let mut rows = vec![];
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| format!("{}: line {line}: {e}", path.display()))?;
        let f = |k: usize| -> Result<f64, String> {
            let s = rec.get(k).unwrap_or("");
            s.parse().map_err(|_| format!("{}: line {line}: `{}` = `{s}` is not a number", path.display(), COLUMNS[k]))
        };
        let n = |k: usize| -> Result<u64, String> {
            let s = rec.get(k).unwrap_or("");
            s.parse().map_err(|_| format!("{}: line {line}: `{}` = `{s}` is not a count", path.display(), COLUMNS[k]))
        };
        rows.push(Row {
            t: f(0)?,
            state_seq: n(1)?,
            h_d: [f(2)?, f(3)?],
            h: [f(4)?, f(5)?],
            dist_error: f(6)?,
            v_c: [f(7)?, f(8)?],
            v_ref: [f(9)?, f(10)?],
            theta_hat: [f(11)?, f(12)?, f(13)?, f(14)?, f(15)?, f(16)?],
            compute_ns: n(17)?,
            v: [f(18)?, f(19)?],
            flags: n(20)?.min(u32::MAX as u64) as u32,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("tlog-{}-{name}.csv", std::process::id()));
        let _ = std::fs::remove_file(&p);
        p
    }

    fn tel(t: f64, seq: u64) -> Telemetry {
        Telemetry {
            t,
            state_seq: seq,
            dist_error: 0.5 * t,
            theta_hat: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            ..Default::default()
        }
    }

    #[test]
    fn a_restart_appends_and_the_rows_read_back() {
        let p = tmp("append");
        let c = VelocityCommand { u_ref: 0.25, w_ref: -0.5, ..Default::default() };
        let mut l = TelemetryLog::create(&p).unwrap();
        l.row(&tel(0.1, 1), &c).unwrap();
        l.close().unwrap();
        let mut l = TelemetryLog::create(&p).unwrap();
        l.row(&tel(0.2, 2), &c).unwrap();
        l.close().unwrap();
        let rows = read(&p).unwrap();
        assert_eq!(rows.len(), 2, "the second controller appended");
        assert_eq!((rows[1].t, rows[1].state_seq, rows[1].v_ref), (0.2, 2, [0.25, -0.5]));
        assert_eq!(rows[0].theta_hat[5], 6.0);
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_file_with_other_columns_is_refused_and_a_torn_row_is_ended() {
        let p = tmp("other");
        std::fs::write(&p, "a,b\n1,2\n").unwrap();
        let e = TelemetryLog::create(&p).err().unwrap();
        assert!(e.contains("other columns") && e.contains("tlog-"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n1,2\n", "left as it was");
        // a killed controller's half row
        std::fs::write(&p, format!("{}\n0.1,1,0", COLUMNS.join(","))).unwrap();
        let mut l = TelemetryLog::create(&p).unwrap();
        l.row(&tel(0.2, 2), &VelocityCommand::default()).unwrap();
        l.close().unwrap();
        let e = read(&p).unwrap_err();
        assert!(e.contains("line 2"), "the torn row is named: {e}");
        let _ = std::fs::remove_file(&p);
    }
}

//! A reference path from a timestamped CSV file of waypoints `t,x,y` (seconds, metres), with a
//! natural cubic spline per axis so that h_d' and h_d'' are continuous.
//!
//! The file may start with a header line (`t,x,y`) and contain `#` comment lines. Times must
//! increase strictly; at least two waypoints are needed. Before the first waypoint the reference
//! holds the first point, after the last it holds the last one (with zero velocity). Any defect is
//! reported with the file and line number; loading never panics.

use std::path::{Path, PathBuf};

use crate::{RefPoint, Vec2};

/// Why a trajectory could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// The file could not be read.
    #[error("cannot read trajectory file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A malformed line.
    #[error("{path}:{line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// Fewer than two waypoints.
    #[error("{path}: needs at least 2 waypoints, found {count}")]
    TooFew {
        /// The file.
        path: PathBuf,
        /// How many there were.
        count: usize,
    },
}

/// Natural cubic spline coefficients for one axis: values and second derivatives at the knots.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Spline {
    y: Vec<f64>,
    m: Vec<f64>,
}

impl Spline {
    /// Solves the tridiagonal system for the knot second derivatives (natural ends: M_0 = M_n = 0).
    fn natural(t: &[f64], y: &[f64]) -> Spline {
        let n = t.len();
        let mut m = vec![0.0; n];
        if n > 2 {
            let mut c_prime = vec![0.0; n];
            let mut d_prime = vec![0.0; n];
            for i in 1..n - 1 {
                let h0 = t[i] - t[i - 1];
                let h1 = t[i + 1] - t[i];
                let a = h0 / 6.0;
                let b = (h0 + h1) / 3.0;
                let c = h1 / 6.0;
                let d = (y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0;
                let denom = b - a * c_prime[i - 1];
                c_prime[i] = c / denom;
                d_prime[i] = (d - a * d_prime[i - 1]) / denom;
            }
            for i in (1..n - 1).rev() {
                m[i] = d_prime[i] - c_prime[i] * m[i + 1];
            }
        }
        Spline { y: y.to_vec(), m }
    }

    /// Value, first and second derivative inside segment `i` at fractional position.
    fn eval(&self, i: usize, h: f64, a: f64, b: f64) -> (f64, f64, f64) {
        let (y0, y1, m0, m1) = (self.y[i], self.y[i + 1], self.m[i], self.m[i + 1]);
        let v = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
        let d = (y1 - y0) / h - (3.0 * a * a - 1.0) / 6.0 * h * m0 + (3.0 * b * b - 1.0) / 6.0 * h * m1;
        let dd = a * m0 + b * m1;
        (v, d, dd)
    }
}

/// Largest |x|, |y| of a waypoint [m].
const MAX_POS_M: f64 = 1e5;
/// Largest |t| of a waypoint [s].
const MAX_T_S: f64 = 1e7;
/// Smallest time step between waypoints [s].
const MIN_DT_S: f64 = 1e-3;

/// The loaded path.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CsvPath {
    t: Vec<f64>,
    x: Spline,
    y: Spline,
}

impl CsvPath {
    /// Reads and checks a CSV file.
    pub fn load(path: &Path) -> Result<Self, TrajectoryError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io { path: path.to_path_buf(), source })?;
        Self::parse(&text, path)
    }

    /// Parses CSV text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, TrajectoryError> {
        let line_err = |line: u64, message: String| TrajectoryError::Line { path: path.to_path_buf(), line, message };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let (mut ts, mut xs, mut ys) = (Vec::new(), Vec::new(), Vec::new());
        for (index, record) in reader.records().enumerate() {
            let record = record.map_err(|e| {
                let line = e.position().map(|p| p.line()).unwrap_or(0);
                line_err(line, e.to_string())
            })?;
            let line = record.position().map(|p| p.line()).unwrap_or(index as u64 + 1);
            if index == 0 && record.get(0).is_some_and(|f| f.parse::<f64>().is_err()) {
                let header: Vec<&str> = record.iter().collect();
                if header != ["t", "x", "y"] {
                    return Err(line_err(line, format!("header must be `t,x,y`, found `{}`", header.join(","))));
                }
                continue;
            }
            if record.len() != 3 {
                return Err(line_err(line, format!("expected 3 fields (t,x,y), found {}", record.len())));
            }
            let mut vals = [0.0; 3];
            for (col, (name, field)) in ["t", "x", "y"].iter().zip(record.iter()).enumerate() {
                let v: f64 = field
                    .parse()
                    .map_err(|_| line_err(line, format!("column {} ({name}): `{field}` is not a number", col + 1)))?;
                if !v.is_finite() {
                    return Err(line_err(line, format!("column {} ({name}): `{field}` is not finite", col + 1)));
                }
                // physical ranges keep the spline finite: a 100 km workspace, 115 days of path
                let (lim, unit) = if col == 0 { (MAX_T_S, "s") } else { (MAX_POS_M, "m") };
                if v.abs() > lim {
                    return Err(line_err(
                        line,
                        format!("column {} ({name}): {v} is outside [-{lim}, {lim}] {unit}", col + 1),
                    ));
                }
                vals[col] = v;
            }
            if let Some(&prev) = ts.last() {
                if vals[0] < prev + MIN_DT_S {
                    return Err(line_err(
                        line,
                        format!("time {} does not increase by at least {MIN_DT_S} s (previous {prev})", vals[0]),
                    ));
                }
            }
            ts.push(vals[0]);
            xs.push(vals[1]);
            ys.push(vals[2]);
        }
        if ts.len() < 2 {
            return Err(TrajectoryError::TooFew { path: path.to_path_buf(), count: ts.len() });
        }
        Ok(CsvPath { x: Spline::natural(&ts, &xs), y: Spline::natural(&ts, &ys), t: ts })
    }

    /// The rows as a path: at least two, times increasing by at least 1 ms (`Err` names the
    /// first row that is not). For timed missions, whose rows were checked finite already.
    pub fn from_rows(rows: &[[f64; 3]]) -> Result<Self, String> {
        if rows.len() < 2 {
            return Err(format!("needs at least 2 rows, found {}", rows.len()));
        }
        for (i, w) in rows.windows(2).enumerate() {
            if w[1][0] < w[0][0] + MIN_DT_S {
                return Err(format!("row {}: time {} does not increase by at least {MIN_DT_S} s", i + 2, w[1][0]));
            }
        }
        let col = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
        let (ts, xs, ys) = (col(0), col(1), col(2));
        Ok(CsvPath { x: Spline::natural(&ts, &xs), y: Spline::natural(&ts, &ys), t: ts })
    }

    /// The waypoints' times [s].
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// Time span [first, last] of the waypoints [s].
    pub fn span(&self) -> (f64, f64) {
        (self.t[0], self.t[self.t.len() - 1])
    }

    /// h_d, h_d', h_d'' at time `t` (no allocation). Any f64 is accepted: before the first
    /// waypoint, or for a NaN time, the reference holds the first waypoint; after the last, the
    /// last.
    pub fn sample(&self, t: f64) -> RefPoint {
        let n = self.t.len();
        let hold =
            |i: usize| RefPoint { pos: Vec2::new(self.x.y[i], self.y.y[i]), vel: Vec2::zeros(), acc: Vec2::zeros() };
        if t.is_nan() || t <= self.t[0] {
            return hold(0);
        }
        if t >= self.t[n - 1] {
            return hold(n - 1);
        }
        // index of the segment [t_i, t_i+1) containing t
        let i = self.t.partition_point(|&k| k <= t) - 1;
        let h = self.t[i + 1] - self.t[i];
        let b = (t - self.t[i]) / h;
        let a = 1.0 - b;
        let (px, vx, ax) = self.x.eval(i, h, a, b);
        let (py, vy, ay) = self.y.eval(i, h, a, b);
        RefPoint { pos: Vec2::new(px, py), vel: Vec2::new(vx, vy), acc: Vec2::new(ax, ay) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CsvPath, TrajectoryError> {
        CsvPath::parse(text, Path::new("ref.csv"))
    }

    #[test]
    fn any_time_samples_finitely() {
        let p = parse("t,x,y\n0,0,0\n1,0.5,1\n2,1.0,2\n").unwrap();
        for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, -f64::MAX, 5e-324, 1.5] {
            let s = p.sample(t);
            assert!(s.pos.x.is_finite() && s.vel.x.is_finite() && s.acc.y.is_finite(), "t = {t}: {s:?}");
        }
    }

    #[test]
    fn non_finite_waypoints_are_refused_with_their_line() {
        for bad in ["1,-1e309,1", "1,nan,1", "1,0.5,inf", "inf,0.5,1", "1,-1e308,1", "1.0000001,0,0"] {
            let e = parse(&format!("t,x,y\n0,0,0\n1,0,0\n{bad}\n2,1.0,2\n")).unwrap_err().to_string();
            assert!(e.contains("ref.csv:4:"), "{bad}: {e}");
        }
    }

    #[test]
    fn spline_passes_through_the_waypoints_and_reproduces_a_line_exactly() {
        let p = parse("t,x,y\n0,0,0\n1,0.5,1\n2,1.0,2\n4,2.0,4\n").unwrap();
        for (t, x) in [(0.5, 0.25), (1.0, 0.5), (3.0, 1.5)] {
            let s = p.sample(t);
            assert!((s.pos.x - x).abs() < 1e-12 && (s.pos.y - 2.0 * x).abs() < 1e-12);
            assert!((s.vel - Vec2::new(0.5, 1.0)).norm() < 1e-12);
            assert!(s.acc.norm() < 1e-12);
        }
    }

    #[test]
    fn spline_of_a_sampled_circle_has_accurate_derivatives() {
        let mut text = String::from("# a circle, 1 m, 0.2 rad/s\n");
        for k in 0..=200 {
            let t = k as f64 * 0.5;
            text += &format!("{t},{},{}\n", (0.2 * t).cos(), (0.2 * t).sin());
        }
        let p = parse(&text).unwrap();
        let t = 37.3;
        let s = p.sample(t);
        assert!((s.pos - Vec2::new((0.2 * t).cos(), (0.2 * t).sin())).norm() < 1e-5);
        assert!((s.vel - Vec2::new(-0.2 * (0.2 * t).sin(), 0.2 * (0.2 * t).cos())).norm() < 1e-5);
        assert!((s.acc - Vec2::new(-0.04 * (0.2 * t).cos(), -0.04 * (0.2 * t).sin())).norm() < 1e-4);
    }

    #[test]
    fn holds_the_ends() {
        let p = parse("0,1,1\n1,2,2\n").unwrap();
        assert_eq!(p.sample(-5.0).pos, Vec2::new(1.0, 1.0));
        assert_eq!(p.sample(5.0).pos, Vec2::new(2.0, 2.0));
        assert_eq!(p.sample(5.0).vel, Vec2::zeros());
    }

    #[test]
    fn malformed_lines_are_reported_with_their_line_number() {
        let e = parse("t,x,y\n0,0,0\n1,abc,0\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv:3: column 2 (x): `abc` is not a number");
        let e = parse("t,x,y\n0,0,0\n1,0\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv:3: expected 3 fields (t,x,y), found 2");
        let e = parse("0,0,0\n# comment\n1,0,0\n1,1,1\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv:4: time 1 does not increase by at least 0.001 s (previous 1)");
        let e = parse("0,0,0\n1,inf,0\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv:2: column 2 (x): `inf` is not finite");
        let e = parse("time,x,y\n0,0,0\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv:1: header must be `t,x,y`, found `time,x,y`");
        let e = parse("t,x,y\n0,0,0\n").unwrap_err().to_string();
        assert_eq!(e, "ref.csv: needs at least 2 waypoints, found 1");
    }

    #[test]
    fn invalid_utf8_and_garbage_never_panic() {
        for text in ["\u{0}\u{1},,\n", ",,,\n\n\n", "1e400,0,0\n2,0,0\n", "\"unterminated,1,2\n"] {
            let _ = parse(text);
        }
    }
}

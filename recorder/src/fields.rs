//! One field table per recorded message, read by every export: the CSV columns
//! (`export --csv`), the MCAP/Foxglove JSON messages and their schemas (`export --mcap`, the
//! live view). A field added to a message is added here once and appears in all of them.

use shared_types::{Diagnostics, Ranges, RobotState, Telemetry, VelocityCommand};

/// A field's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    /// A counter, stamp or bit set.
    U(u64),
    /// A physical quantity.
    F(f64),
    /// A vector: its CSV column names (one per component) and its components.
    A(&'static [&'static str], &'a [f64]),
}

/// A field: its name and value.
pub type Field<'a> = (&'static str, Value<'a>);

use Value::{A, F, U};

/// The fields of a robot state (`guard`: the collision guard's word, `RobotState::guard`).
pub fn state(m: &RobotState) -> [Field<'_>; 10] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("seq", U(m.seq)),
        ("x", F(m.x)),
        ("y", F(m.y)),
        ("psi", F(m.psi)),
        ("u", F(m.u)),
        ("w", F(m.w)),
        ("epoch", U(m.epoch as u64)),
        ("guard", U(m.guard as u64)),
        ("session_start_ns", U(m.session_start_ns)),
    ]
}

/// The fields of a velocity command.
pub fn command(m: &VelocityCommand) -> [Field<'_>; 5] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("seq", U(m.seq)),
        ("state_seq", U(m.state_seq)),
        ("u_ref", F(m.u_ref)),
        ("w_ref", F(m.w_ref)),
    ]
}

/// The fields of a controller step's telemetry.
pub fn telemetry(m: &Telemetry) -> [Field<'_>; 12] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("state_seq", U(m.state_seq)),
        ("compute_ns", U(m.compute_ns)),
        ("t", F(m.t)),
        ("h_d", A(&["h_d_x", "h_d_y"], &m.h_d)),
        ("h", A(&["h_x", "h_y"], &m.h)),
        ("v_c", A(&["v_c_u", "v_c_w"], &m.v_c)),
        ("v_tilde", A(&["v_tilde_u", "v_tilde_w"], &m.v_tilde)),
        ("theta_hat", A(&["theta_1", "theta_2", "theta_3", "theta_4", "theta_5", "theta_6"], &m.theta_hat)),
        ("dist_error", F(m.dist_error)),
        ("flags", U(m.flags as u64)),
        ("saturated_steps", U(m.saturated_steps)),
    ]
}

/// The columns of the ranges by disc.
pub const RANGE_COLUMNS: [&str; shared_types::sonar::MAX_DISCS] = [
    "range_0", "range_1", "range_2", "range_3", "range_4", "range_5", "range_6", "range_7", "range_8", "range_9",
    "range_10", "range_11", "range_12", "range_13", "range_14", "range_15", "range_16", "range_17", "range_18",
    "range_19", "range_20", "range_21", "range_22", "range_23", "range_24", "range_25", "range_26", "range_27",
    "range_28", "range_29", "range_30", "range_31",
];

/// Each disc's range of a period [m] (no echo: the maximum; not read this period or invalid:
/// NaN), indexed by disc, into `out`.
pub fn ranges_by_disc(m: &Ranges, out: &mut [f64; shared_types::sonar::MAX_DISCS]) {
    out.fill(f64::NAN);
    for r in m.used() {
        if let Some(slot) = out.get_mut(r.disc as usize) {
            *slot = if r.status == shared_types::messages::RANGE_INVALID { f64::NAN } else { r.range_m };
        }
    }
}

/// The fields of a period's ranges: the readings by disc ([`ranges_by_disc`]) and the bumpers.
pub fn ranges<'a>(m: &Ranges, by_disc: &'a [f64; shared_types::sonar::MAX_DISCS]) -> [Field<'a>; 5] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("state_seq", U(m.state_seq)),
        ("count", U(m.count as u64)),
        ("stall_bumpers", U(m.stall_bumpers as u64)),
        ("range_m", A(&RANGE_COLUMNS, by_disc)),
    ]
}

/// The fields of the robot link's diagnostics.
pub fn diagnostics(m: &Diagnostics) -> [Field<'_>; 18] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("battery_v", F(m.battery_v)),
        ("stall_bumpers", U(m.stall_bumpers as u64)),
        ("flags", U(m.flags as u64)),
        ("link_state", U(m.link_state as u64)),
        ("packets", U(m.packets)),
        ("bad_checksum", U(m.bad_checksum)),
        ("bad_length", U(m.bad_length)),
        ("garbage_bytes", U(m.garbage_bytes)),
        ("link_losses", U(m.link_losses)),
        ("stale_commands", U(m.stale_commands)),
        ("implausible_commands", U(m.implausible_commands)),
        ("misstamped_commands", U(m.misstamped_commands)),
        ("guard_limited", U(m.guard_limited)),
        ("guard_stopped", U(m.guard_stopped)),
        ("guard_bumper", U(m.guard_bumper)),
        ("guard_unknown", U(m.guard_unknown)),
        ("invalid_ranges", U(m.invalid_ranges)),
    ]
}

/// The CSV column names of `fields` (a vector gives one column per component).
pub fn columns(fields: &[Field<'_>]) -> Vec<&'static str> {
    fields
        .iter()
        .flat_map(|(name, v)| match v {
            A(names, _) => names.to_vec(),
            _ => vec![*name],
        })
        .collect()
}

/// Appends the CSV cells of `fields` to `out`: integers as they are, floats in the shortest form
/// that reads back to the same value.
pub fn cells(fields: &[Field<'_>], out: &mut Vec<String>) {
    for (_, v) in fields {
        match v {
            U(u) => out.push(u.to_string()),
            F(x) => out.push(format!("{x:?}")),
            A(_, xs) => out.extend(xs.iter().map(|x| format!("{x:?}"))),
        }
    }
}

/// `fields` as one JSON object (a vector as an array; a non-finite float as null), keys in the
/// table's order. Written with `serde_json::to_writer` into a reused buffer it allocates
/// nothing (the live view, the MCAP export).
#[derive(Debug, Clone, Copy)]
pub struct Json<'f, 'a>(pub &'f [Field<'a>]);

impl serde::Serialize for Json<'_, '_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (name, v) in self.0 {
            match v {
                U(u) => m.serialize_entry(name, u)?,
                F(x) => m.serialize_entry(name, x)?,
                A(_, xs) => m.serialize_entry(name, xs)?,
            }
        }
        m.end()
    }
}

/// The JSON Schema of `fields`' object, titled `title`.
pub fn schema(title: &str, fields: &[Field<'_>]) -> String {
    let props: Vec<String> = fields
        .iter()
        .map(|(name, v)| match v {
            A(..) => format!(r#""{name}":{{"type":"array","items":{{"type":"number"}}}}"#),
            _ => format!(r#""{name}":{{"type":"number"}}"#),
        })
        .collect();
    format!(r#"{{"title":"{title}","type":"object","properties":{{{}}}}}"#, props.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_has_a_cell_and_every_field_a_json_key() {
        let t = Telemetry { theta_hat: [1.0, 2.0, 3.0, 4.0, 5.0, f64::NAN], ..Default::default() };
        let f = telemetry(&t);
        let mut c = vec![];
        cells(&f, &mut c);
        assert_eq!(columns(&f).len(), c.len());
        assert_eq!(columns(&f).len(), 21, "4 scalars, 4 pairs, theta_1..6, 3 scalars");
        assert_eq!(c[columns(&f).iter().position(|n| *n == "theta_6").unwrap()], "NaN");
        let mut buf = vec![];
        serde_json::to_writer(&mut buf, &Json(&f)).unwrap();
        let j: serde_json::Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(j.as_object().unwrap().len(), f.len());
        assert_eq!(j["theta_hat"][1], 2.0);
        assert!(j["theta_hat"][5].is_null(), "NaN is null in JSON");
        assert!(buf.starts_with(br#"{"timestamp_ns":0,"state_seq":0"#), "the table's order");
    }

    #[test]
    fn floats_read_back_exactly() {
        let s = RobotState { x: 0.1 + 0.2, y: -1e-300, ..Default::default() };
        let mut c = vec![];
        cells(&state(&s), &mut c);
        assert_eq!(c[2].parse::<f64>().unwrap(), s.x);
        assert_eq!(c[3].parse::<f64>().unwrap(), s.y);
    }
}

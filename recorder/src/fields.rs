//! One field table per recorded message, read by every export: the CSV columns
//! (`export --csv`), the MCAP/Foxglove JSON messages and their schemas (`export --mcap`, the
//! live view). A field added to a message is added here once and appears in all of them.

use shared_types::{Diagnostics, RobotState, Telemetry, VelocityCommand};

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

/// The fields of a robot state.
pub fn state(m: &RobotState) -> [Field<'_>; 9] {
    [
        ("timestamp_ns", U(m.timestamp_ns)),
        ("seq", U(m.seq)),
        ("x", F(m.x)),
        ("y", F(m.y)),
        ("psi", F(m.psi)),
        ("u", F(m.u)),
        ("w", F(m.w)),
        ("epoch", U(m.epoch as u64)),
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

/// The fields of the robot link's diagnostics.
pub fn diagnostics(m: &Diagnostics) -> [Field<'_>; 13] {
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

//! `--set key=value`: any scenario key set from the command line, validated like the file.
//!
//! The key is the dotted path of the TOML key (`controller.adaptation.law`,
//! `plant.limits.u_max`, `runtime.command_bound_factor`); the value is a TOML value (`0.5`,
//! `true`, `[1.0, 2.0]`, `"robust"`), or, when it is not one, the text as a string (`robust`).
//! The scenario is built from the file (or the built-in default) with the overrides applied, then
//! deserialised and validated as a whole, so a wrong key or value is refused with the same
//! error a file would get, naming the override.

use super::Scenario;
use crate::ConfigError;

/// One override, parsed: (dotted key, value).
pub fn parse_set(set: &str) -> Result<(Vec<String>, toml::Value), ConfigError> {
    let bad = |why: &str| ConfigError::Parse { origin: format!("--set {set}"), message: why.to_string() };
    let (key, value) = set.split_once('=').ok_or_else(|| bad("expected key=value"))?;
    let path: Vec<String> = key.trim().split('.').map(|k| k.trim().to_string()).collect();
    if path.iter().any(|k| k.is_empty() || !k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')) {
        return Err(bad("the key must be a dotted path of TOML keys, like controller.adaptation.law"));
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok((path, parsed))
}

/// `base` (a scenario as TOML) with every override of `sets` applied, deserialised and
/// validated.
pub fn apply(base: toml::Table, sets: &[String], origin: &str) -> Result<Scenario, ConfigError> {
    let mut root = base;
    for set in sets {
        let (path, value) = parse_set(set)?;
        let (last, parents) = path.split_last().expect("a key has one part at least");
        let mut table = &mut root;
        for (i, k) in parents.iter().enumerate() {
            let entry = table.entry(k.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(ConfigError::Parse {
                        origin: format!("--set {set}"),
                        message: format!("`{}` is not a table", path[..=i].join(".")),
                    })
                }
            };
        }
        table.insert(last.clone(), value);
    }
    let text =
        toml::to_string(&root).map_err(|e| ConfigError::Parse { origin: origin.into(), message: e.to_string() })?;
    let what = format!("{origin} with --set {}", sets.join(" --set "));
    Scenario::from_toml_str(&text, &what).map_err(|e| match e {
        ConfigError::Parse { .. } => e,
        other => ConfigError::Parse { origin: what, message: other.to_string() },
    })
}

/// `scenario` (the file's text, or the built-in default when `None`) with the overrides.
pub fn scenario_with(text: Option<&str>, sets: &[String], origin: &str) -> Result<Scenario, ConfigError> {
    let base: toml::Table = match text {
        Some(t) => {
            toml::from_str(t).map_err(|e| ConfigError::Parse { origin: origin.into(), message: e.to_string() })?
        }
        None => toml::Table::try_from(Scenario::default())
            .map_err(|e| ConfigError::Parse { origin: origin.into(), message: e.to_string() })?,
    };
    apply(base, sets, origin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::UpdateLaw;

    #[test]
    fn the_built_in_default_round_trips_unchanged() {
        assert_eq!(scenario_with(None, &[], "default").unwrap(), Scenario::default());
    }

    #[test]
    fn keys_are_set_and_validated_like_the_file() {
        let sets = ["controller.adaptation.law=robust".to_string(), "plant.limits.u_max = 0.5".to_string()];
        let s = scenario_with(None, &sets, "default").unwrap();
        assert_eq!(s.controller.adaptation.law, UpdateLaw::Robust);
        assert_eq!(s.plant.limits.u_max, 0.5);
        let e = scenario_with(None, &["plant.limits.u_max=-1".into()], "default").unwrap_err().to_string();
        assert!(e.contains("plant.limits.u_max") && e.contains("--set"), "{e}");
        let e = scenario_with(None, &["controller.nonsense=1".into()], "default").unwrap_err().to_string();
        assert!(e.contains("nonsense"), "{e}");
        let e = scenario_with(None, &["no equals sign".into()], "default").unwrap_err().to_string();
        assert!(e.contains("key=value"), "{e}");
        let e = scenario_with(None, &["name.x=1".into()], "default").unwrap_err().to_string();
        assert!(e.contains("`name` is not a table"), "{e}");
    }
}

//! Configuration errors: each names the key, the offending value and what is allowed.

use std::path::PathBuf;

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not fit the schema (unknown key, wrong type).
    /// The message from `toml` names the line, column and key.
    #[error("{origin}: {message}")]
    Parse {
        /// The file name or "<string>".
        origin: String,
        /// What the parser said.
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("`{key}` = {value} is invalid: {allowed}")]
    Invalid {
        /// Dotted path of the key, e.g. `plant.theta.values[0]`.
        key: String,
        /// The value as written.
        value: String,
        /// What would have been accepted.
        allowed: String,
    },
    /// A preset name that does not exist.
    #[error("`{key}` = \"{name}\" is not a known preset; known presets: {known}")]
    UnknownPreset {
        /// Dotted path of the key.
        key: String,
        /// The name given.
        name: String,
        /// The names that exist.
        known: String,
    },
}

impl ConfigError {
    /// Shorthand for [`ConfigError::Invalid`].
    pub fn invalid(key: impl Into<String>, value: impl Shown, allowed: impl Into<String>) -> Self {
        ConfigError::Invalid { key: key.into(), value: value.shown(), allowed: allowed.into() }
    }
}

/// A value as an error message shows it: numbers in their shortest round-trip form (`1e308`,
/// not 309 digits; `0.1`, not `0.1000000000000000055`), text as it is.
pub trait Shown {
    /// The text.
    fn shown(&self) -> String;
}

impl Shown for f64 {
    fn shown(&self) -> String {
        // Debug is the shortest form that reads back to the same bits, with an exponent when
        // that is shorter; integral values drop the ".0" Debug adds
        let s = format!("{self:?}");
        s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
    }
}

impl Shown for f32 {
    fn shown(&self) -> String {
        (*self as f64).shown()
    }
}

macro_rules! shown_display {
    ($($t:ty),*) => {$(
        impl Shown for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
shown_display!(u8, u16, u32, u64, usize, i32, i64, str, String, bool);

impl<T: Shown + ?Sized> Shown for &T {
    fn shown(&self) -> String {
        (**self).shown()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_shown_in_their_shortest_form() {
        assert_eq!(1e308.shown(), "1e308");
        assert_eq!((-f64::MAX).shown(), "-1.7976931348623157e308");
        assert_eq!(0.1.shown(), "0.1");
        assert_eq!(250.0.shown(), "250");
        assert_eq!(f64::NAN.shown(), "NaN");
        let e = ConfigError::invalid("plant.limits.u_max", 1e308, "must be within [0, 100]");
        assert!(e.to_string().len() < 80, "{e}");
    }
}

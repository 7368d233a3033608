//! Small range checks that produce [`ConfigError::Invalid`] naming the key.

use crate::ConfigError;

pub(crate) fn finite(key: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ConfigError::invalid(key, v, "must be a finite number"))
    }
}

pub(crate) fn positive(key: &str, v: f64) -> Result<f64, ConfigError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::invalid(key, v, "must be > 0"))
    }
}

/// `lo <= v <= hi`.
pub(crate) fn within(key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
    finite(key, v)?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(ConfigError::invalid(key, v, format!("must be within [{lo}, {hi}]")))
    }
}

pub(crate) fn all_within<const N: usize>(key: &str, v: &[f64; N], lo: f64, hi: f64) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        within(&format!("{key}[{i}]"), *x, lo, hi)?;
    }
    Ok(())
}

/// `0 < v <= hi`.
pub(crate) fn positive_at_most(key: &str, v: f64, hi: f64) -> Result<f64, ConfigError> {
    positive(key, v)?;
    if v <= hi {
        Ok(v)
    } else {
        Err(ConfigError::invalid(key, v, format!("must be within (0, {hi}]")))
    }
}

/// Physical ranges shared by the configuration: every float of a scenario has one, so that an
/// accepted configuration gives a finite closed loop.
pub(crate) mod range {
    /// |position| of anything in the workspace [m].
    pub const POS_M: f64 = 1e5;
    /// |velocity| [m/s] and |turn rate| [rad/s].
    pub const VEL: f64 = 100.0;
    /// |acceleration| [m/s^2, rad/s^2].
    pub const ACC: f64 = 1000.0;
    /// Gains k and saturations l of the laws.
    pub const GAIN: (f64, f64) = (1e-4, 1000.0);
    /// |theta_i| of a parameter set.
    pub const THETA: f64 = 1000.0;
    /// Times [s].
    pub const TIME_S: f64 = 1e7;
}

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

pub(crate) fn non_negative(key: &str, v: f64) -> Result<f64, ConfigError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::invalid(key, v, "must be >= 0"))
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

pub(crate) fn all_finite<const N: usize>(key: &str, v: &[f64; N]) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{key}[{i}]"), *x)?;
    }
    Ok(())
}

pub(crate) fn all_non_negative<const N: usize>(key: &str, v: &[f64; N]) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        non_negative(&format!("{key}[{i}]"), *x)?;
    }
    Ok(())
}

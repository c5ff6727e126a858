//! The checks every family's `validate` shares; an error names the section and the key.

/// A scene parameter out of range: the config section, the key and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("[{section}] {key}: {why}")]
pub struct ParamError {
    pub section: String,
    pub key: String,
    pub why: String,
}

/// The error for `[section] key`.
pub fn bad(section: &str, key: &str, why: impl std::fmt::Display) -> ParamError {
    ParamError { section: section.into(), key: key.into(), why: why.to_string() }
}

pub fn positive(section: &str, key: &str, v: f64) -> Result<(), ParamError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(section, key, format!("must be positive, got {v}")))
    }
}

pub fn non_negative(section: &str, key: &str, v: f64) -> Result<(), ParamError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(bad(section, key, format!("must be ≥ 0, got {v}")))
    }
}

/// The gravity keys shared by the families that draw gravity per scene: the magnitude range
/// in order and the tilt within 0..=180 degrees.
pub fn gravity_range(section: &str, min: f64, max: f64, max_angle: f64) -> Result<(), ParamError> {
    ordered(section, "min_gravity", min, "max_gravity", max)?;
    if !(0.0..=180.0).contains(&max_angle) {
        return Err(bad(section, "max_gravity_angle", "must be within 0..=180 degrees"));
    }
    Ok(())
}

/// A gravity range that may include zero gravity (the stress suite's gravity ×0): `min ≥ 0`,
/// `max` finite, and the checks of [`gravity_range`].
pub fn weightless_gravity_range(section: &str, min: f64, max: f64, max_angle: f64) -> Result<(), ParamError> {
    non_negative(section, "min_gravity", min)?;
    if !max.is_finite() {
        return Err(bad(section, "max_gravity", format!("must be finite, got {max}")));
    }
    gravity_range(section, min, max, max_angle)
}

/// Whether a gravity range draws anything: a tilt or a magnitude interval.
pub fn draws_gravity(min: f64, max: f64, max_angle: f64) -> bool {
    max_angle > 0.0 || min != max
}

pub fn ordered(section: &str, lo_key: &str, lo: f64, hi_key: &str, hi: f64) -> Result<(), ParamError> {
    if lo <= hi {
        Ok(())
    } else {
        Err(bad(section, lo_key, format!("{lo} exceeds {hi_key} = {hi}")))
    }
}

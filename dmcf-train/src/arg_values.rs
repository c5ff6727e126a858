//! Parsers of numeric command-line values (clap `value_parser`s): a zero, negative or
//! non-finite value where the option needs a positive one is rejected with the option named by
//! clap, before any work is done.

/// A positive, finite real (`--dt`, `--density-radius`, `--radius`, …).
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be positive and finite, got {s}"))
    }
}

/// [`positive_f64`] as f32 (finite as f32 too).
pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v = positive_f64(s)? as f32;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be positive and finite in single precision, got {s}"))
    }
}

/// A real that is zero or positive, finite (`--gravity-scale`: 0 is the weightless case).
pub fn non_negative_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be zero or positive and finite, got {s}"))
    }
}

/// A count of at least 1 (`--bins`, `--steps`, …).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    if v >= 1 {
        Ok(v)
    } else {
        Err("must be at least 1".into())
    }
}

/// A finite 3-vector written `x,y,z` (negative components allowed: `0,-9.81,0`).
pub fn vector3(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected three components x,y,z, got `{s}`"));
    }
    let mut v = [0.0f32; 3];
    for (c, p) in v.iter_mut().zip(&parts) {
        *c = p.parse().map_err(|_| format!("`{p}` is not a number (in `{s}`)"))?;
        if !c.is_finite() {
            return Err(format!("components must be finite, got `{s}`"));
        }
    }
    Ok(v)
}

/// `--set section.key=value`, the one override flag of every command that reads a training config.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct Overrides {
    /// Override a config key: `--set section.key=value` (TOML value; repeatable; a relative
    /// path is from the current directory).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
}

/// `--checkpoint`, the model of every command that runs one.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CheckpointArg {
    /// Checkpoint (default: the config's [weights], or the run's best.ckpt).
    #[arg(long)]
    pub checkpoint: Option<std::path::PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_negative_and_non_finite_values_are_rejected() {
        assert_eq!(positive_f64("0.0025"), Ok(0.0025));
        for bad in ["0", "-1", "nan", "inf", "-inf", "x", ""] {
            assert!(positive_f64(bad).is_err(), "{bad}");
            assert!(positive_f32(bad).is_err(), "{bad}");
        }
        assert!(positive_f32("1e300").is_err(), "infinite as f32");
        assert_eq!(at_least_one("64"), Ok(64));
        assert!(at_least_one("0").is_err() && at_least_one("-3").is_err() && at_least_one("2.5").is_err());
    }

    #[test]
    fn vectors_take_negative_components() {
        assert_eq!(vector3("0,-9.81,0"), Ok([0.0, -9.81, 0.0]));
        assert_eq!(vector3(" 1, 2 ,3"), Ok([1.0, 2.0, 3.0]));
        for bad in ["0,-9.81", "1,2,3,4", "0,nan,0", "0,inf,0", "a,b,c"] {
            assert!(vector3(bad).is_err(), "{bad}");
        }
    }
}

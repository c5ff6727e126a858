//! The 2D dam break used to validate the solver against experiments: a column of width `a` and
//! height `n²·a` released from hydrostatic rest behind a gate, its surge front `Z = z/a` tracked
//! against dimensionless time `T = t·√(2g/a)` (Martin & Moyce 1952's variables).

use super::scene::{box_boundary, lattice_block};
use super::{Solver, SolverConfig, SolverError};

/// Martin & Moyce (1952), a = 2.25 in: surge front `(T, Z)` at the tabulated marks, as reproduced
/// in many SPH validations. Its source labels it the square column (n² = 1); its T values also
/// agree within 3 % with PySPH's digitisation of the paper's n² = 2 series (a = 2.25 in, Fig. 3),
/// and the two aspect ratios differ by only 3–6 % in T in our runs, so it is compared with both.
pub const MARTIN_MOYCE: [(f64, f64); 10] = [
    (0.41, 1.11),
    (0.84, 1.22),
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
];

/// Koshizuka & Oka (1996), their own experiment with a column of width L = 0.146 m and height 2L
/// (n² = 2): surge front `(T, Z)` with T = t·√(2g/L), Z = z/L, as digitised in PySPH's
/// `db_exp_data.py`.
pub const KOSHIZUKA_OKA: [(f64, f64); 7] =
    [(0.381, 1.111), (0.769, 1.252), (1.153, 1.505), (1.537, 1.892), (1.935, 2.241), (2.323, 2.615), (2.719, 3.003)];

/// Gravity of the experiments (m/s²).
const G: f64 = 9.81;

/// One dam-break run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamBreak {
    /// Column width a (m).
    pub width: f64,
    /// Height over width, n².
    pub aspect: f64,
    /// Particle spacing (m).
    pub spacing: f64,
    /// Fluid XSPH viscosity.
    pub viscosity: f64,
    /// Wall friction (XSPH against the wall particles; 0 = free slip).
    pub boundary_viscosity: f64,
    /// Time the column settles behind the gate before it is lifted (s).
    pub settle: f64,
}

impl Default for DamBreak {
    fn default() -> Self {
        Self { width: 0.1, aspect: 1.0, spacing: 0.004, viscosity: 0.01, boundary_viscosity: 0.1, settle: 0.5 }
    }
}

/// The surge front at one tabulated time, against the experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontSample {
    /// Dimensionless time T = t·√(2g/a).
    pub big_t: f64,
    /// Simulated front Z = z/a (frontmost particle + half a spacing).
    pub z: f64,
    /// The experiment's Z at `big_t`.
    pub z_exp: f64,
}

impl FrontSample {
    /// Relative deviation (Z − Z_exp) / Z_exp.
    pub fn deviation(&self) -> f64 {
        (self.z - self.z_exp) / self.z_exp
    }
}

impl DamBreak {
    /// Settles the column behind a gate at x = a, lifts the gate at t = 0 and samples the front
    /// at every `(T, Z_exp)` of `reference` (ascending T). The tank is 5a wide (8a for n² > 1, so
    /// the front stays clear of the far wall up to T ≈ 3.5) and a + n²a high.
    ///
    /// # Errors
    /// [`SolverError::Config`] naming the field when a length, the aspect or a coefficient is
    /// not a positive (coefficients: non-negative) finite number, or the column holds no particle;
    /// the solver's own errors otherwise.
    pub fn run(&self, reference: &[(f64, f64)]) -> Result<Vec<FrontSample>, SolverError> {
        let bad =
            |what: &str, v: f64| SolverError::Config(format!("dam break: {what} must be a positive number, got {v}"));
        for (what, v) in [("width", self.width), ("aspect", self.aspect), ("spacing", self.spacing)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(bad(what, v));
            }
        }
        for (what, v) in
            [("viscosity", self.viscosity), ("boundary_viscosity", self.boundary_viscosity), ("settle", self.settle)]
        {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SolverError::Config(format!("dam break: {what} must be ≥ 0, got {v}")));
            }
        }
        if self.spacing > self.width.min(self.aspect * self.width) {
            return Err(SolverError::Config(format!(
                "dam break: spacing {} is wider than the column ({} × {} m)",
                self.spacing,
                self.width,
                self.aspect * self.width
            )));
        }
        let (a, d) = (self.width, self.spacing);
        let mut cfg = SolverConfig::new(2, d);
        cfg.viscosity = self.viscosity;
        cfg.boundary_viscosity = self.boundary_viscosity;
        let active = cfg.active_axes();
        let x = lattice_block([0.0, 0.0, 0.0], [a, self.aspect * a, 0.0], d, active);
        let (long, high) = (if self.aspect > 1.0 { 8.0 } else { 5.0 } * a, (1.0 + self.aspect.max(1.0)) * a);
        let (tank, _) = box_boundary([0.0, 0.0, 0.0], [long, high, 0.0], d, 2, active);
        let (gated, _) = box_boundary([0.0, 0.0, 0.0], [a, high, 0.0], d, 2, active);
        let v = vec![[0.0; 3]; x.len()];
        let mut s = Solver::new(cfg, x, v, gated)?;
        s.advance(self.settle)?;
        s.v.iter_mut().for_each(|v| *v = [0.0; 3]);
        s.time = 0.0;
        s.set_boundary(tank);
        let rate = (2.0 * G / a).sqrt();
        let mut out = Vec::with_capacity(reference.len());
        for &(big_t, z_exp) in reference {
            s.advance((big_t / rate - s.time).max(0.0))?;
            let front = s.x.iter().map(|p| p[0]).fold(f64::MIN, f64::max) + 0.5 * d;
            out.push(FrontSample { big_t, z: front / a, z_exp });
        }
        Ok(out)
    }
}

/// The largest |deviation| of `samples`.
pub fn worst_deviation(samples: &[FrontSample]) -> f64 {
    samples.iter().map(|s| s.deviation().abs()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_curves_are_ascending_and_start_at_the_column() {
        for table in [&MARTIN_MOYCE[..], &KOSHIZUKA_OKA[..]] {
            assert!(table.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 > w[0].1));
            assert!(table[0].1 > 1.0 && table[0].1 < 1.2);
        }
    }

    #[test]
    fn a_coarse_front_moves_forward_from_the_gate() {
        // 1 cm spacing: a quick run, only the direction and the start are checked here; the
        // experiment comparison is in tests/sph_validation.rs.
        let run = DamBreak { spacing: 0.01, settle: 0.2, ..DamBreak::default() };
        let samples = run.run(&MARTIN_MOYCE[..4]).unwrap();
        assert!(samples.windows(2).all(|w| w[1].z > w[0].z));
        assert!(samples[0].z > 1.0 && samples[0].z < 1.3, "{samples:?}");
    }

    #[test]
    fn bad_settings_are_errors_naming_the_field() {
        for (run, field) in [
            (DamBreak { spacing: 0.0, ..DamBreak::default() }, "spacing"),
            (DamBreak { aspect: f64::NAN, ..DamBreak::default() }, "aspect"),
            (DamBreak { boundary_viscosity: -1.0, ..DamBreak::default() }, "boundary_viscosity"),
            (DamBreak { spacing: 0.5, ..DamBreak::default() }, "wider than the column"),
        ] {
            let err = run.run(&MARTIN_MOYCE).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }
}

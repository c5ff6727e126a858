//! Augmentation of training scenes by rotation (`[train] rotation`): about the gravity axis, one
//! of the cube's 24, or uniform over all rotations; and a scene turned as a whole.

use dmcf_core::network::rotation::{rotate_points, Rotation};
use dmcf_core::simulator::Scene;
use rand::Rng;

/// The rotation of one training scene that `[train] rotation` asks for (none: the identity,
/// drawing nothing).
pub(crate) fn draw_rotation(t: &crate::train::config::TrainSection, rng: &mut impl Rng) -> Rotation {
    use crate::train::config::SceneRotation;
    match t.rotation {
        SceneRotation::Any => random_rotation(rng),
        SceneRotation::Cube => cube_rotations()[rng.gen_range(0..24)],
        SceneRotation::GravityAxis => rotation_about_y(rng.gen_range(0.0..std::f32::consts::TAU)),
        SceneRotation::None => Rotation::IDENTITY,
    }
}

/// Rotation about y (the gravity axis) by `angle` radians.
pub fn rotation_about_y(angle: f32) -> Rotation {
    let (s, c) = angle.sin_cos();
    Rotation([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
}

/// A rotation drawn uniformly over SO(3): the unit quaternion of four standard normal draws
/// (its direction is uniform on the 3-sphere, which covers SO(3) twice, evenly).
pub fn random_rotation(rng: &mut impl Rng) -> Rotation {
    let q: [f64; 4] = std::array::from_fn(|_| rng.sample::<f64, _>(rand_distr::StandardNormal));
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    let [w, x, y, z] = q.map(|v| v / n);
    let m = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ];
    Rotation(m.map(|r| r.map(|v| v as f32)))
}

/// The 24 rotations that map the coordinate axes onto themselves: the signed permutation
/// matrices of determinant +1.
pub fn cube_rotations() -> Vec<Rotation> {
    let perms = [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]];
    let mut out = Vec::with_capacity(24);
    for (i, perm) in perms.iter().enumerate() {
        // The first three are even permutations, the last three odd.
        let parity = if i < 3 { 1.0 } else { -1.0 };
        for signs in 0..8u32 {
            let sign = |k: usize| if signs >> k & 1 == 1 { -1.0f32 } else { 1.0 };
            if sign(0) * sign(1) * sign(2) != parity {
                continue;
            }
            let mut m = [[0.0f32; 3]; 3];
            for (row, &col) in perm.iter().enumerate() {
                m[row][col] = sign(row);
            }
            out.push(Rotation(m));
        }
    }
    out
}

pub(crate) fn rotate_scene(scene: &Scene, r: &Rotation) -> Scene {
    Scene {
        boundary: rotate_points(r, &scene.boundary),
        normals: rotate_points(r, &scene.normals),
        gravity: r.apply(&scene.gravity),
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn rotation_about_gravity_keeps_heights_and_distances() {
        let p = vec![[1.0f32, 2.0, 0.5], [-0.3, 0.1, 0.7]];
        let q = rotate_points(&rotation_about_y(1.234), &p);
        for (a, b) in p.iter().zip(&q) {
            assert_eq!(a[1], b[1]);
            assert!(((a[0] * a[0] + a[2] * a[2]) - (b[0] * b[0] + b[2] * b[2])).abs() < 1e-6);
        }
        let d = |u: &[f32; 3], v: &[f32; 3]| (0..3).map(|k| (u[k] - v[k]).powi(2)).sum::<f32>();
        assert!((d(&p[0], &p[1]) - d(&q[0], &q[1])).abs() < 1e-5);
    }

    fn det3(m: &[[f64; 3]; 3]) -> f64 {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// Random rotations are proper (orthonormal, det +1) and send gravity every way: over 4000
    /// draws the image of −y averages to ~0 (σ of each component ≈ 1/√(3·4000) ≈ 0.009) and
    /// lands within 30° of each of the six axis directions about as often as a uniform
    /// direction does (the cap's share of the sphere, (1 − cos 30°)/2 = 6.7 %, σ ≈ 0.4 %).
    #[test]
    fn random_rotations_are_proper_and_uniform() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 4000;
        let mut mean = [0.0f64; 3];
        let mut near = [0usize; 6];
        for _ in 0..n {
            let r = random_rotation(&mut rng);
            let m = r.0.map(|row| row.map(|v| v as f64));
            for i in 0..3 {
                for j in 0..3 {
                    let dot: f64 = (0..3).map(|k| m[i][k] * m[j][k]).sum();
                    assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5, "R Rᵀ = I: {m:?}");
                }
            }
            let det = det3(&m);
            assert!((det - 1.0).abs() < 1e-5, "a rotation, not a reflection: det {det}");
            let g = r.apply(&[0.0, -1.0, 0.0]);
            for k in 0..3 {
                mean[k] += g[k] as f64 / n as f64;
                if g[k] as f64 > 30f64.to_radians().cos() {
                    near[2 * k] += 1;
                }
                if (-g[k] as f64) > 30f64.to_radians().cos() {
                    near[2 * k + 1] += 1;
                }
            }
        }
        assert!(mean.iter().all(|m| m.abs() < 0.05), "mean image of -y: {mean:?}");
        for c in near {
            let f = c as f64 / n as f64;
            assert!((f - 0.067).abs() < 0.015, "fraction within 30 degrees of an axis direction: {f} ({near:?})");
        }
    }

    /// 24 distinct proper rotations, each a signed permutation, closed under composition, and
    /// between them they turn -y into each of the six axis directions four times.
    #[test]
    fn the_cube_has_24_rotations_that_send_gravity_to_each_wall() {
        let rs = cube_rotations();
        assert_eq!(rs.len(), 24);
        let mul = |a: &Rotation, b: &Rotation| {
            Rotation(std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a.0[i][k] * b.0[k][j]).sum())))
        };
        for (i, a) in rs.iter().enumerate() {
            let m = a.0.map(|row| row.map(|v| v as f64));
            assert_eq!(det3(&m), 1.0, "{m:?}");
            assert!(rs[..i].iter().all(|b| b != a), "distinct");
            for b in &rs {
                assert!(rs.contains(&mul(a, b)), "closed under composition");
            }
        }
        let mut hits = std::collections::HashMap::new();
        for r in &rs {
            let g = r.apply(&[0.0, -1.0, 0.0]);
            *hits.entry(g.map(|v| v as i32)).or_insert(0) += 1;
        }
        assert_eq!(hits.len(), 6, "{hits:?}");
        assert!(hits.values().all(|&n| n == 4), "{hits:?}");
    }

    /// Each `[train] rotation` gives its kind of rotation: none the identity, `gravity_axis` one
    /// that keeps y, `cube` one of the cube's (sending gravity to every axis direction over 200
    /// draws), `any` one that sends gravity off the axes.
    #[test]
    fn each_rotation_key_draws_its_kind_of_rotation() {
        let section = |text: &str| toml::from_str::<crate::train::config::TrainSection>(text).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let draws = |t: &crate::train::config::TrainSection, rng: &mut ChaCha8Rng| {
            (0..200).map(|_| draw_rotation(t, rng).apply(&[0.0, -1.0, 0.0])).collect::<Vec<_>>()
        };
        assert!(draws(&section(""), &mut rng).iter().all(|g| *g == [0.0, -1.0, 0.0]));
        assert!(draws(&section("rotation = 'gravity_axis'"), &mut rng).iter().all(|g| (g[1] + 1.0).abs() < 1e-6));
        let cube = cube_rotations();
        let t = section("rotation = 'cube'");
        let mut seen = std::collections::HashSet::new();
        for _ in 0..200 {
            let r = draw_rotation(&t, &mut rng);
            assert!(cube.contains(&r));
            seen.insert(r.apply(&[0.0, -1.0, 0.0]).map(|v| v as i32));
        }
        assert_eq!(seen.len(), 6, "gravity along every axis direction: {seen:?}");
        let off_axis =
            draws(&section("rotation = 'any'"), &mut rng).iter().filter(|g| g.iter().all(|v| v.abs() < 0.9)).count();
        assert!(off_axis > 100, "{off_axis} of 200 off the axes");
    }

    #[test]
    fn rotation_any_needs_3d_and_no_rotation_normalisation() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.toml");
        let write = |model: &str| {
            std::fs::write(&p, format!("[data]\ndataset = 'ds'\n[model]\n{model}\n[train]\nrotation = 'any'\n"))
                .unwrap();
            crate::train::config::TrainConfig::from_file(&p, &[])
        };
        let e = write("preset = 'liquid3d'\nrotation_normalisation = true").unwrap_err().to_string();
        assert!(
            e.contains("train.rotation = \"any\"") && e.contains("rotation_normalisation") && e.contains("c.toml"),
            "{e}"
        );
        let e = write("preset = 'column1d'\nrotation_normalisation = false").unwrap_err().to_string();
        assert!(e.contains("train.rotation = \"any\"") && e.contains("3D"), "{e}");
        let c = write("preset = 'liquid3d'\nrotation_normalisation = false").unwrap();
        assert_eq!(c.train.rotation, crate::train::config::SceneRotation::Any);
        // One key, one rotation: the booleans it replaced are unknown keys, named.
        std::fs::write(&p, "[data]\ndataset = 'ds'\n[model]\npreset = 'liquid3d'\n[train]\nrotate_cube = true\n")
            .unwrap();
        let e = crate::train::config::TrainConfig::from_file(&p, &[]).unwrap_err().to_string();
        assert!(e.contains("rotate_cube") && e.contains("c.toml"), "{e}");
    }
}

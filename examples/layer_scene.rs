//! Writes a scene file (the original format) of a fluid layer in a box: `cols × rows` particles
//! at `spacing` metres (2D: x–y; 3D: `cols × rows × depth`, the layer `depth` particles deep),
//! jittered by a tenth of the spacing, at rest, in a box of wall particles (a floor and two side walls, two particles thick). For decomposed
//! rollouts and their timing (`scripts/domain_scaling.sh`).
//!
//!     cargo run --release --example layer_scene -- OUT COLS ROWS SPACING [DEPTH]

use dmcf_data::{Boundary, Frame};
use rand::{Rng, SeedableRng};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        anyhow::bail!("usage: layer_scene OUT COLS ROWS SPACING [DEPTH]");
    }
    let out = std::path::PathBuf::from(&args[0]);
    let cols: usize = args[1].parse()?;
    let rows: usize = args[2].parse()?;
    let h: f32 = args[3].parse()?;
    let depth: usize = args.get(4).map(|d| d.parse()).transpose()?.unwrap_or(0);
    if cols == 0 || rows == 0 || !(h > 0.0 && h.is_finite()) {
        anyhow::bail!("COLS and ROWS must be at least 1 and SPACING positive, got {cols}, {rows}, {h}");
    }
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let zs = depth.max(1);
    let mut pos = Vec::new();
    for i in 0..cols {
        for j in 0..rows {
            for k in 0..zs {
                let mut jit = || r.gen_range(-0.1..0.1) * h;
                let z = if depth == 0 { 0.0 } else { k as f32 * h + jit() };
                pos.push([i as f32 * h + jit(), (j as f32 + 1.0) * h + jit(), z]);
            }
        }
    }
    let mut wall = Vec::new();
    for i in 0..cols + 8 {
        for j in 0..2 {
            for k in 0..zs + if depth == 0 { 0 } else { 8 } {
                let z = if depth == 0 { 0.0 } else { (k as f32 - 4.0) * h };
                wall.push([(i as f32 - 4.0) * h, -(j as f32) * h, z]);
            }
        }
    }
    let mut normals = vec![[0.0, 1.0, 0.0]; wall.len()];
    // Side walls, so that the layer stays in its box.
    for (x, nx) in [(-4.0 * h, 1.0), ((cols + 3) as f32 * h, -1.0)] {
        for i in 0..2 {
            for j in 1..rows + 8 {
                for k in 0..zs + if depth == 0 { 0 } else { 8 } {
                    let z = if depth == 0 { 0.0 } else { (k as f32 - 4.0) * h };
                    wall.push([x - nx * i as f32 * h, j as f32 * h, z]);
                    normals.push([nx, 0.0, 0.0]);
                }
            }
        }
    }
    let (n, nw) = (pos.len(), wall.len());
    let f = Frame {
        scene_id: "layer".into(),
        pos,
        vel: vec![[0.0; 3]; n],
        m: vec![h.powi(if depth == 0 { 2 } else { 3 }) * 1000.0; n],
        viscosity: vec![0.0; n],
        boundary: Some(Boundary { pos: wall, normals }),
        ..Default::default()
    };
    dmcf_data::write_frames(&out, &[f])?;
    println!("{}: {n} fluid particles, {nw} wall particles", out.display());
    Ok(())
}

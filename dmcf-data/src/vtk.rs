//! VTK XML PolyData (`.vtp`) export of frames for ParaView: fluid and boundary particles as
//! vertices with `velocity` (m/s), `density` (the kernel sum `Σ_j (1 − |d|²/r²)³` of
//! [`crate::metrics::density`], the quantity of the max-density metric) and `type` (0 fluid,
//! 1 boundary).

use std::fmt::Write as _;
use std::path::Path;

use crate::error::DataError;
use crate::format::{Frame, Vec3};
use crate::io::write_atomic;
use crate::metrics::density;

/// Median nearest-neighbour distance of `points` (a particle-spacing estimate), metres.
pub fn median_spacing(points: &[Vec3]) -> Option<f32> {
    if points.len() < 2 {
        return None;
    }
    let tree: kiddo::ImmutableKdTree<f32, 3> = kiddo::ImmutableKdTree::new_from_slice(points).ok()?;
    let mut d: Vec<f32> = points
        .iter()
        .map(|p| {
            let nn = tree
                .query(p)
                .nearest_n::<kiddo::SquaredEuclidean<f32>>(std::num::NonZeroUsize::new(2).unwrap())
                .execute();
            nn.iter().map(|n| n.distance).filter(|&x| x > 0.0).fold(f32::INFINITY, f32::min).sqrt()
        })
        .filter(|x| x.is_finite())
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Some(d[d.len() / 2])
}

/// The `.vtp` document of one frame; `boundary` is drawn as type-1 particles, `radius` is the
/// density kernel's support.
pub fn frame_to_vtp(frame: &Frame, boundary: &[Vec3], radius: f32) -> String {
    let rho_fluid = density(&frame.pos, boundary, radius);
    let n = frame.len() + boundary.len();
    let mut s = String::with_capacity(n * 80);
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">");
    s.push_str("<Points>\n<DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for p in frame.pos.iter().chain(boundary) {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    s.push_str("</DataArray>\n</Points>\n<PointData Scalars=\"density\" Vectors=\"velocity\">\n");
    s.push_str("<DataArray type=\"Float32\" Name=\"velocity\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for v in frame.vel.iter().chain(std::iter::repeat_n(&[0.0f32; 3], boundary.len())) {
        let _ = writeln!(s, "{} {} {}", v[0], v[1], v[2]);
    }
    s.push_str("</DataArray>\n<DataArray type=\"Float32\" Name=\"density\" format=\"ascii\">\n");
    for r in &rho_fluid {
        let _ = writeln!(s, "{}", *r as f32);
    }
    for _ in boundary {
        s.push_str("0\n");
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int32\" Name=\"type\" format=\"ascii\">\n");
    for i in 0..n {
        s.push_str(if i < frame.len() { "0\n" } else { "1\n" });
    }
    s.push_str(
        "</DataArray>\n</PointData>\n<Verts>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n",
    );
    for i in 0..n {
        let _ = writeln!(s, "{i}");
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">\n");
    for i in 1..=n {
        let _ = writeln!(s, "{i}");
    }
    s.push_str("</DataArray>\n</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n");
    s
}

/// Writes every frame of `frames` as `<dir>/<stem>_<frame>.vtp` (atomically); the boundary of
/// the first frame that has one is drawn in all. Returns the files written.
pub fn write_vtp_series(
    frames: &[Frame],
    dir: &Path,
    stem: &str,
    radius: Option<f32>,
) -> Result<Vec<std::path::PathBuf>, DataError> {
    let boundary: Vec<Vec3> =
        frames.iter().find_map(|f| f.boundary.as_ref()).map(|b| b.pos.clone()).unwrap_or_default();
    let radius = radius.or_else(|| frames.first().and_then(|f| median_spacing(&f.pos)).map(|d| 2.0 * d)).unwrap_or(0.1);
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let path = dir.join(format!("{stem}_{i:05}.vtp"));
            write_atomic(&path, frame_to_vtp(f, &boundary, radius).as_bytes())?;
            Ok(path)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtp_has_every_particle_and_array() {
        let f = Frame {
            pos: vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]],
            vel: vec![[1.0, 0.0, 0.0]; 3],
            m: vec![1.0; 3],
            viscosity: vec![0.0; 3],
            ..Default::default()
        };
        let doc = frame_to_vtp(&f, &[[0.0, -0.1, 0.0]], 0.25);
        assert!(doc.contains("NumberOfPoints=\"4\""));
        for name in ["velocity", "density", "type", "connectivity", "offsets"] {
            assert!(doc.contains(&format!("Name=\"{name}\"")), "{name}");
        }
        assert_eq!(doc.matches("<DataArray").count(), doc.matches("</DataArray>").count());
        assert!((median_spacing(&f.pos).unwrap() - 0.1).abs() < 1e-6);
        let dir = tempfile::tempdir().unwrap();
        let files = write_vtp_series(&[f.clone(), f], dir.path(), "x", None).unwrap();
        assert_eq!(files.len(), 2);
        assert!(files[1].ends_with("x_00001.vtp"));
    }
}

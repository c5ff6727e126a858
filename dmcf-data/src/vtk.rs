//! VTK XML PolyData (`.vtp`) export of frames for ParaView: fluid and boundary particles as
//! vertices with `velocity` (m/s), `density` (the kernel sum `Σ_j (1 − |d|²/r²)³` of
//! [`crate::metrics::density`], the quantity of the max-density metric) and `type` (0 fluid,
//! 1 boundary).

use std::fmt::Write as _;
use std::path::Path;

use crate::error::DataError;
use crate::format::{Frame, Point};
use crate::io::write_atomic;
use crate::metrics::density;

/// Median nearest-neighbour distance of `points` (a particle-spacing estimate), metres.
pub fn median_spacing(points: &[Point]) -> Option<f32> {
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

/// Above this many points a `.vtp` is written in VTK's raw binary appended encoding (about a
/// third of the ASCII size, read without parsing); below it in ASCII, readable by eye.
pub const BINARY_ABOVE_POINTS: usize = 10_000;

/// One data array of a `.vtp` document.
enum Array {
    F32 { name: &'static str, components: usize, data: Vec<f32> },
    I32 { name: &'static str, data: Vec<i32> },
}

impl Array {
    fn header(&self, format: &str) -> String {
        match self {
            Array::F32 { name, components, .. } => {
                let name = if name.is_empty() { String::new() } else { format!(" Name=\"{name}\"") };
                format!("<DataArray type=\"Float32\"{name} NumberOfComponents=\"{components}\" format=\"{format}\"")
            }
            Array::I32 { name, .. } => format!("<DataArray type=\"Int32\" Name=\"{name}\" format=\"{format}\""),
        }
    }

    fn ascii(&self, s: &mut String) {
        match self {
            Array::F32 { components, data, .. } => {
                for row in data.chunks(*components) {
                    let line: Vec<String> = row.iter().map(|v| v.to_string()).collect();
                    let _ = writeln!(s, "{}", line.join(" "));
                }
            }
            Array::I32 { data, .. } => {
                for v in data {
                    let _ = writeln!(s, "{v}");
                }
            }
        }
    }

    fn bytes(&self) -> Vec<u8> {
        match self {
            Array::F32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            Array::I32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
}

/// The `.vtp` document of one frame; `boundary` is drawn as type-1 particles, `radius` is the
/// density kernel's support; `binary`: the raw appended encoding instead of ASCII.
pub fn frame_to_vtp(frame: &Frame, boundary: &[Point], radius: f32, binary: bool) -> Vec<u8> {
    let rho_fluid = density(&frame.pos, boundary, radius);
    let n = frame.len() + boundary.len();
    let points = frame.pos.iter().chain(boundary).flatten().copied().collect();
    let velocity = frame.vel.iter().chain(std::iter::repeat_n(&[0.0f32; 3], boundary.len())).flatten().copied();
    let density = rho_fluid.iter().map(|&r| r as f32).chain(std::iter::repeat_n(0.0, boundary.len()));
    let arrays = [
        Array::F32 { name: "", components: 3, data: points },
        Array::F32 { name: "velocity", components: 3, data: velocity.collect() },
        Array::F32 { name: "density", components: 1, data: density.collect() },
        Array::I32 { name: "type", data: (0..n).map(|i| i32::from(i >= frame.len())).collect() },
        Array::I32 { name: "connectivity", data: (0..n as i32).collect() },
        Array::I32 { name: "offsets", data: (1..=n as i32).collect() },
    ];
    let mut s = String::with_capacity(if binary { 2048 } else { n * 80 });
    let mut appended: Vec<u8> = Vec::new();
    let mut array = |s: &mut String, a: &Array| {
        if binary {
            let _ = writeln!(s, "{} offset=\"{}\"/>", a.header("appended"), appended.len());
            let bytes = a.bytes();
            appended.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
            appended.extend_from_slice(&bytes);
        } else {
            s.push_str(&a.header("ascii"));
            s.push_str(">\n");
            a.ascii(s);
            s.push_str("</DataArray>\n");
        }
    };
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n<PolyData>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">");
    s.push_str("<Points>\n");
    array(&mut s, &arrays[0]);
    s.push_str("</Points>\n<PointData Scalars=\"density\" Vectors=\"velocity\">\n");
    for a in &arrays[1..4] {
        array(&mut s, a);
    }
    s.push_str("</PointData>\n<Verts>\n");
    for a in &arrays[4..] {
        array(&mut s, a);
    }
    s.push_str("</Verts>\n</Piece>\n</PolyData>\n");
    let mut out = s.into_bytes();
    if binary {
        out.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
        out.extend_from_slice(&appended);
        out.extend_from_slice(b"\n</AppendedData>\n");
    }
    out.extend_from_slice(b"</VTKFile>\n");
    out
}

/// The ParaView collection of a series: one `<DataSet timestep=…>` per file, times in seconds
/// (`dt` per frame) or frame numbers without a time step.
pub fn pvd(files: &[std::path::PathBuf], dt: Option<f64>) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n");
    for (i, f) in files.iter().enumerate() {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let t = dt.map_or(i as f64, |dt| i as f64 * dt);
        let _ = writeln!(s, "<DataSet timestep=\"{t}\" part=\"0\" file=\"{name}\"/>");
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    s
}

/// Writes every frame of `frames` as `<dir>/<stem>_<frame>.vtp` (atomically; binary above
/// [`BINARY_ABOVE_POINTS`]) and the series as `<dir>/<stem>.pvd` with each frame's time (`dt`
/// seconds per frame; frame numbers without one); the boundary of the first frame that has one
/// is drawn in all. Returns the `.vtp` files written.
pub fn write_vtp_series(
    frames: &[Frame],
    dir: &Path,
    stem: &str,
    radius: Option<f32>,
    dt: Option<f64>,
) -> Result<Vec<std::path::PathBuf>, DataError> {
    let boundary: Vec<Point> =
        frames.iter().find_map(|f| f.boundary.as_ref()).map(|b| b.pos.clone()).unwrap_or_default();
    let radius = radius.or_else(|| frames.first().and_then(|f| median_spacing(&f.pos)).map(|d| 2.0 * d)).unwrap_or(0.1);
    let files = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let path = dir.join(format!("{stem}_{i:05}.vtp"));
            let binary = f.len() + boundary.len() > BINARY_ABOVE_POINTS;
            write_atomic(&path, &frame_to_vtp(f, &boundary, radius, binary))?;
            Ok(path)
        })
        .collect::<Result<Vec<_>, DataError>>()?;
    write_atomic(&dir.join(format!("{stem}.pvd")), pvd(&files, dt).as_bytes())?;
    Ok(files)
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
        let doc = String::from_utf8(frame_to_vtp(&f, &[[0.0, -0.1, 0.0]], 0.25, false)).unwrap();
        assert!(doc.contains("NumberOfPoints=\"4\""));
        for name in ["velocity", "density", "type", "connectivity", "offsets"] {
            assert!(doc.contains(&format!("Name=\"{name}\"")), "{name}");
        }
        assert_eq!(doc.matches("<DataArray").count(), doc.matches("</DataArray>").count());
        assert!((median_spacing(&f.pos).unwrap() - 0.1).abs() < 1e-6);
        let dir = tempfile::tempdir().unwrap();
        let files = write_vtp_series(&[f.clone(), f], dir.path(), "x", None, Some(0.0025)).unwrap();
        assert_eq!(files.len(), 2);
        assert!(files[1].ends_with("x_00001.vtp"));
        let pvd = std::fs::read_to_string(dir.path().join("x.pvd")).unwrap();
        assert!(pvd.contains(r#"timestep="0" part="0" file="x_00000.vtp""#), "{pvd}");
        assert!(pvd.contains(r#"timestep="0.0025" part="0" file="x_00001.vtp""#), "{pvd}");
    }

    /// The binary document holds the same arrays: each `offset` points at a UInt32 byte count
    /// followed by the little-endian values.
    #[test]
    fn binary_vtp_holds_the_same_values() {
        let f = Frame {
            pos: vec![[0.0, 0.5, 0.0], [0.1, 0.5, 0.25]],
            vel: vec![[1.0, -2.0, 3.0]; 2],
            m: vec![1.0; 2],
            viscosity: vec![0.0; 2],
            ..Default::default()
        };
        let doc = frame_to_vtp(&f, &[[0.0, -0.1, 0.0]], 0.25, true);
        let start = doc.windows(2).position(|w| w == b"\n_").unwrap() + 2;
        let head = String::from_utf8_lossy(&doc[..start]).to_string();
        let offsets: Vec<usize> =
            head.split("offset=\"").skip(1).map(|t| t.split('"').next().unwrap().parse().unwrap()).collect();
        assert_eq!(offsets.len(), 6, "{head}");
        let block = |k: usize| {
            let at = start + offsets[k];
            let len = u32::from_le_bytes(doc[at..at + 4].try_into().unwrap()) as usize;
            doc[at + 4..at + 4 + len].chunks_exact(4).map(|b| b.try_into().unwrap()).collect::<Vec<[u8; 4]>>()
        };
        let points: Vec<f32> = block(0).into_iter().map(f32::from_le_bytes).collect();
        assert_eq!(points, vec![0.0, 0.5, 0.0, 0.1, 0.5, 0.25, 0.0, -0.1, 0.0]);
        let velocity: Vec<f32> = block(1).into_iter().map(f32::from_le_bytes).collect();
        assert_eq!(&velocity[..3], &[1.0, -2.0, 3.0]);
        let types: Vec<i32> = block(3).into_iter().map(i32::from_le_bytes).collect();
        assert_eq!(types, vec![0, 0, 1]);
        assert!(doc.ends_with(b"</AppendedData>\n</VTKFile>\n"));
    }
}

//! The original datasets' file format (docs/method.md §8): `*.msgpack.zst`, zstd over one msgpack
//! array of frame maps, numpy arrays in msgpack-numpy encoding.
//!
//! A frame map has msgpack-str keys `pos` f32[N,3], `vel` f32[N,3], `m` f32[N],
//! `viscosity` f32[N], `frame_id` (numpy int64 scalar), `scene_id` (str), optionally `grav`
//! f32[3]; the first frame of a file also has `box` f32[M,3] and `box_normals` f32[M,3].
//! A numpy array is a map with msgpack-**bin** keys
//! `{nd: true, type: '<f4', kind: b'', shape: [..], data: bin}` (C order, little endian); a
//! numpy scalar is `{nd: false, type: '<i8', data: bin}`.
//!
//! [`encode_frames`] writes exactly the layout Python's `msgpack.packb(frames,
//! use_bin_type=True, default=msgpack_numpy.encode)` writes (same key order, same compact
//! encodings), so our files are byte-compatible with the reference tools' files.

use std::io::Read;
use std::path::Path;

use rmpv::Value;

use crate::error::DataError;

/// A point or vector, metres (or m/s); 2D data has z = 0. The same type as `dmcf_core::Point`
/// (this crate has no Burn, so it names it too).
pub type Point = [f32; 3];

/// Static boundary particles of a scene: positions and inward wall normals.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Boundary {
    /// `[M, 3]` positions, metres.
    pub pos: Vec<Point>,
    /// `[M, 3]` unit normals pointing into the fluid domain.
    pub normals: Vec<Point>,
}

/// One stored frame of a scene.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// Frame number within the scene.
    pub frame_id: i64,
    /// Scene name, e.g. `sim_0000`.
    pub scene_id: String,
    /// `[N, 3]` fluid particle positions, metres.
    pub pos: Vec<Point>,
    /// `[N, 3]` fluid particle velocities, m/s.
    pub vel: Vec<Point>,
    /// `[N]` particle masses, kg (per unit length/area in 1D/2D).
    pub m: Vec<f32>,
    /// `[N]` kinematic viscosity per particle.
    pub viscosity: Vec<f32>,
    /// Gravity, m/s², when the scene stores it.
    pub grav: Option<Point>,
    /// Boundary particles (present in the first frame of a file).
    pub boundary: Option<Boundary>,
    /// `[N]` which particle of the whole scene each row is, where a file holds one part of a
    /// decomposed scene (`dmcf rollout` on several processes); `None`: rows are the scene's.
    pub id: Option<Vec<u32>>,
}

impl Frame {
    /// Number of fluid particles N.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the frame has no fluid particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
}

/// Upper bound on a decompressed file (a guard against decompression bombs).
pub const MAX_DECOMPRESSED_BYTES: u64 = 8 << 30;

fn nd_u32(values: &[u32]) -> Value {
    Value::Map(vec![
        (bin_key("nd"), Value::Boolean(true)),
        (bin_key("type"), Value::String("<u4".into())),
        (bin_key("kind"), Value::Binary(Vec::new())),
        (bin_key("shape"), Value::Array(vec![Value::from(values.len() as u64)])),
        (bin_key("data"), Value::Binary(values.iter().flat_map(|v| v.to_le_bytes()).collect())),
    ])
}

fn bin_key(k: &str) -> Value {
    Value::Binary(k.as_bytes().to_vec())
}

fn nd_f32(shape: &[usize], values: impl Iterator<Item = f32>) -> Value {
    let data: Vec<u8> = values.flat_map(f32::to_le_bytes).collect();
    Value::Map(vec![
        (bin_key("nd"), Value::Boolean(true)),
        (bin_key("type"), Value::String("<f4".into())),
        (bin_key("kind"), Value::Binary(Vec::new())),
        (bin_key("shape"), Value::Array(shape.iter().map(|&s| Value::from(s as u64)).collect())),
        (bin_key("data"), Value::Binary(data)),
    ])
}

fn nd_vec3(v: &[Point]) -> Value {
    nd_f32(&[v.len(), 3], v.iter().flat_map(|p| p.iter().copied()))
}

fn np_i64(v: i64) -> Value {
    Value::Map(vec![
        (bin_key("nd"), Value::Boolean(false)),
        (bin_key("type"), Value::String("<i8".into())),
        (bin_key("data"), Value::Binary(v.to_le_bytes().to_vec())),
    ])
}

/// The msgpack value of a frame, in the reference tools' key order.
pub fn frame_to_value(f: &Frame) -> Value {
    let mut map = Vec::new();
    let key = |k: &str| Value::String(k.into());
    if let Some(b) = &f.boundary {
        map.push((key("box"), nd_vec3(&b.pos)));
        map.push((key("box_normals"), nd_vec3(&b.normals)));
    }
    map.push((key("frame_id"), np_i64(f.frame_id)));
    map.push((key("scene_id"), Value::String(f.scene_id.clone().into())));
    map.push((key("pos"), nd_vec3(&f.pos)));
    map.push((key("vel"), nd_vec3(&f.vel)));
    map.push((key("m"), nd_f32(&[f.m.len()], f.m.iter().copied())));
    map.push((key("viscosity"), nd_f32(&[f.viscosity.len()], f.viscosity.iter().copied())));
    if let Some(g) = f.grav {
        map.push((key("grav"), nd_f32(&[3], g.into_iter())));
    }
    if let Some(id) = &f.id {
        map.push((key("id"), nd_u32(id)));
    }
    Value::Map(map)
}

/// Uncompressed msgpack bytes of a list of frames.
pub fn encode_frames(frames: &[Frame]) -> Vec<u8> {
    let value = Value::Array(frames.iter().map(frame_to_value).collect());
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, &value).expect("writing msgpack to a Vec cannot fail");
    out
}

/// zstd-compressed msgpack bytes of a list of frames.
pub fn encode_file_bytes(frames: &[Frame], level: i32) -> Vec<u8> {
    zstd::bulk::compress(&encode_frames(frames), level).expect("zstd compression of an in-memory buffer")
}

/// Context for error messages: the file and, once known, the frame.
struct Ctx<'a> {
    file: &'a Path,
    frame: usize,
}

impl Ctx<'_> {
    fn field(&self, field: &str, message: impl Into<String>) -> DataError {
        DataError::Field {
            file: self.file.to_path_buf(),
            frame: self.frame,
            field: field.into(),
            message: message.into(),
        }
    }
}

/// A decoded numpy array: dtype string, shape, raw little-endian bytes.
struct NdArray<'v> {
    dtype: &'v str,
    shape: Vec<usize>,
    data: &'v [u8],
}

fn key_str(k: &Value) -> Option<&str> {
    match k {
        Value::String(s) => s.as_str(),
        Value::Binary(b) => std::str::from_utf8(b).ok(),
        _ => None,
    }
}

fn nd_array<'v>(ctx: &Ctx, field: &str, v: &'v Value) -> Result<NdArray<'v>, DataError> {
    let Value::Map(entries) = v else {
        return Err(ctx.field(field, format!("expected a msgpack-numpy map, found {}", kind(v))));
    };
    let get = |name: &str| entries.iter().find(|(k, _)| key_str(k) == Some(name)).map(|(_, v)| v);
    let dtype = match get("type") {
        Some(Value::String(s)) => s.as_str().ok_or_else(|| ctx.field(field, "numpy `type` is not UTF-8"))?,
        Some(Value::Binary(b)) => std::str::from_utf8(b).map_err(|_| ctx.field(field, "numpy `type` is not UTF-8"))?,
        Some(other) => return Err(ctx.field(field, format!("numpy `type` must be a string, found {}", kind(other)))),
        None => return Err(ctx.field(field, "msgpack-numpy map has no `type`")),
    };
    let data = match get("data") {
        Some(Value::Binary(b)) => b.as_slice(),
        Some(other) => return Err(ctx.field(field, format!("numpy `data` must be bin, found {}", kind(other)))),
        None => return Err(ctx.field(field, "msgpack-numpy map has no `data`")),
    };
    let shape = match (get("nd"), get("shape")) {
        (Some(Value::Boolean(false)), _) => Vec::new(),
        (Some(Value::Boolean(true)), Some(Value::Array(dims))) => dims
            .iter()
            .map(|d| {
                d.as_u64()
                    .map(|d| d as usize)
                    .ok_or_else(|| ctx.field(field, "numpy `shape` entries must be non-negative integers"))
            })
            .collect::<Result<_, _>>()?,
        (Some(Value::Boolean(true)), _) => return Err(ctx.field(field, "numpy array has no `shape` array")),
        _ => return Err(ctx.field(field, "msgpack-numpy map has no boolean `nd`")),
    };
    Ok(NdArray { dtype, shape, data })
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Nil => "nil",
        Value::Boolean(_) => "bool",
        Value::Integer(_) => "integer",
        Value::F32(_) | Value::F64(_) => "float",
        Value::String(_) => "str",
        Value::Binary(_) => "bin",
        Value::Array(_) => "array",
        Value::Map(_) => "map",
        Value::Ext(..) => "ext",
    }
}

/// Float values of a numpy array (`<f4`, or `<f8` converted), checked against `shape`, where
/// `None` entries match any size.
fn floats(ctx: &Ctx, field: &str, v: &Value, shape: &[Option<usize>]) -> Result<(Vec<usize>, Vec<f32>), DataError> {
    let a = nd_array(ctx, field, v)?;
    let ok_shape = a.shape.len() == shape.len() && a.shape.iter().zip(shape).all(|(&s, w)| w.is_none_or(|w| w == s));
    if !ok_shape {
        let want: Vec<String> = shape.iter().map(|s| s.map_or("N".to_string(), |s| s.to_string())).collect();
        return Err(ctx.field(field, format!("shape {:?}, expected [{}]", a.shape, want.join(", "))));
    }
    let count: usize = a.shape.iter().product();
    let values: Vec<f32> = match a.dtype {
        "<f4" | "float32" => {
            if a.data.len() != count * 4 {
                return Err(ctx.field(field, format!("{} data bytes for {count} float32 values", a.data.len())));
            }
            a.data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
        }
        "<f8" | "float64" => {
            if a.data.len() != count * 8 {
                return Err(ctx.field(field, format!("{} data bytes for {count} float64 values", a.data.len())));
            }
            a.data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32).collect()
        }
        other => return Err(ctx.field(field, format!("dtype {other:?}, expected float32 ('<f4')"))),
    };
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        let row = if shape.len() == 2 { format!("row {}", i / a.shape[1]) } else { format!("entry {i}") };
        return Err(ctx.field(field, format!("non-finite value {} at {row}", values[i])));
    }
    Ok((a.shape, values))
}

fn vec3s(ctx: &Ctx, field: &str, v: &Value, n: Option<usize>) -> Result<Vec<Point>, DataError> {
    let (_, vals) = floats(ctx, field, v, &[n, Some(3)])?;
    Ok(vals.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// The `id` array: `n` unsigned 32-bit particle numbers.
fn ids(ctx: &Ctx, v: &Value, n: usize) -> Result<Vec<u32>, DataError> {
    let a = nd_array(ctx, "id", v)?;
    if a.shape != [n] {
        return Err(ctx.field("id", format!("shape {:?}, expected [{n}]", a.shape)));
    }
    match (a.dtype, a.data.len() == 4 * n) {
        ("<u4", true) => Ok(a.data.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect()),
        (t, _) => Err(ctx.field("id", format!("dtype {t:?} with {} bytes, expected {n} uint32 ('<u4')", a.data.len()))),
    }
}

fn frame_id(ctx: &Ctx, v: &Value) -> Result<i64, DataError> {
    if let Some(i) = v.as_i64() {
        return Ok(i);
    }
    let a = nd_array(ctx, "frame_id", v)?;
    if !a.shape.is_empty() {
        return Err(ctx.field("frame_id", format!("expected a scalar, found shape {:?}", a.shape)));
    }
    match (a.dtype, a.data.len()) {
        ("<i8", 8) => Ok(i64::from_le_bytes(a.data.try_into().unwrap())),
        ("<i4", 4) => Ok(i32::from_le_bytes(a.data.try_into().unwrap()) as i64),
        (t, n) => Err(ctx.field("frame_id", format!("expected an int64 scalar, found dtype {t:?} with {n} bytes"))),
    }
}

/// Decodes one frame map.
fn frame_from_value(ctx: &Ctx, v: &Value) -> Result<Frame, DataError> {
    let Value::Map(entries) = v else {
        return Err(DataError::Format {
            file: ctx.file.to_path_buf(),
            message: format!("frame {} is a msgpack {}, expected a map", ctx.frame, kind(v)),
        });
    };
    let get = |name: &str| entries.iter().find(|(k, _)| key_str(k) == Some(name)).map(|(_, v)| v);
    let need = |name: &str| get(name).ok_or_else(|| ctx.field(name, "missing"));
    let pos = vec3s(ctx, "pos", need("pos")?, None)?;
    let n = Some(pos.len());
    let vel = vec3s(ctx, "vel", need("vel")?, n)?;
    let scalar_field = |name: &str| -> Result<Vec<f32>, DataError> {
        match get(name) {
            Some(v) => Ok(floats(ctx, name, v, &[n])?.1),
            None => Err(ctx.field(name, "missing")),
        }
    };
    let m = scalar_field("m")?;
    let viscosity = scalar_field("viscosity")?;
    let frame_id = frame_id(ctx, need("frame_id")?)?;
    let scene_id = match need("scene_id")? {
        Value::String(s) => s.as_str().ok_or_else(|| ctx.field("scene_id", "not UTF-8"))?.to_string(),
        Value::Binary(b) => String::from_utf8(b.clone()).map_err(|_| ctx.field("scene_id", "not UTF-8"))?,
        other => return Err(ctx.field("scene_id", format!("expected a string, found {}", kind(other)))),
    };
    let grav = match get("grav") {
        Some(v) => {
            let (_, g) = floats(ctx, "grav", v, &[Some(3)])?;
            Some([g[0], g[1], g[2]])
        }
        None => None,
    };
    let boundary = match (get("box"), get("box_normals")) {
        (None, None) => None,
        (Some(b), Some(nrm)) => {
            let pos = vec3s(ctx, "box", b, None)?;
            let normals = vec3s(ctx, "box_normals", nrm, Some(pos.len()))?;
            Some(Boundary { pos, normals })
        }
        (Some(_), None) => return Err(ctx.field("box_normals", "missing (the frame has `box`)")),
        (None, Some(_)) => return Err(ctx.field("box", "missing (the frame has `box_normals`)")),
    };
    let id = match get("id") {
        Some(v) => Some(ids(ctx, v, pos.len())?),
        None => None,
    };
    Ok(Frame { frame_id, scene_id, pos, vel, m, viscosity, grav, boundary, id })
}

/// Decodes uncompressed msgpack bytes; `file` names the source in errors.
pub fn decode_frames(bytes: &[u8], file: &Path) -> Result<Vec<Frame>, DataError> {
    let mut cursor = bytes;
    let value = rmpv::decode::read_value(&mut cursor)
        .map_err(|e| DataError::Msgpack { file: file.to_path_buf(), message: e.to_string() })?;
    if !cursor.is_empty() {
        return Err(DataError::Msgpack {
            file: file.to_path_buf(),
            message: format!("{} trailing bytes after the frame list", cursor.len()),
        });
    }
    let Value::Array(frames) = value else {
        return Err(DataError::Format {
            file: file.to_path_buf(),
            message: format!("top-level msgpack value is a {}, expected an array of frames", kind(&value)),
        });
    };
    frames.iter().enumerate().map(|(frame, v)| frame_from_value(&Ctx { file, frame }, v)).collect()
}

/// Decompresses zstd bytes (at most [`MAX_DECOMPRESSED_BYTES`]) and decodes them.
pub fn decode_file_bytes(bytes: &[u8], file: &Path) -> Result<Vec<Frame>, DataError> {
    let zerr = |message: String| DataError::Zstd { file: file.to_path_buf(), message };
    let decoder = zstd::stream::read::Decoder::new(bytes).map_err(|e| zerr(e.to_string()))?;
    let mut raw = Vec::new();
    decoder.take(MAX_DECOMPRESSED_BYTES + 1).read_to_end(&mut raw).map_err(|e| zerr(e.to_string()))?;
    if raw.len() as u64 > MAX_DECOMPRESSED_BYTES {
        return Err(zerr(format!("decompresses to more than {MAX_DECOMPRESSED_BYTES} bytes")));
    }
    decode_frames(&raw, file)
}

/// The keys of every frame map of a `*.msgpack.zst` file, in stored order (for inspection:
/// which optional fields a dataset has).
pub fn frame_keys(bytes: &[u8], file: &Path) -> Result<Vec<Vec<String>>, DataError> {
    let zerr = |message: String| DataError::Zstd { file: file.to_path_buf(), message };
    let decoder = zstd::stream::read::Decoder::new(bytes).map_err(|e| zerr(e.to_string()))?;
    let mut raw = Vec::new();
    decoder.take(MAX_DECOMPRESSED_BYTES + 1).read_to_end(&mut raw).map_err(|e| zerr(e.to_string()))?;
    let value = rmpv::decode::read_value(&mut &raw[..])
        .map_err(|e| DataError::Msgpack { file: file.to_path_buf(), message: e.to_string() })?;
    let Value::Array(frames) = value else {
        return Err(DataError::Format { file: file.to_path_buf(), message: "top-level value is not an array".into() });
    };
    Ok(frames
        .iter()
        .map(|f| match f {
            Value::Map(entries) => entries.iter().filter_map(|(k, _)| key_str(k).map(str::to_string)).collect(),
            _ => Vec::new(),
        })
        .collect())
}

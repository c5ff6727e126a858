//! The original dataset format: the reference file written by Python's msgpack + msgpack-numpy
//! + zstandard reads to exactly its JSON dump, our encoder reproduces its msgpack bytes, our
//! files read back bit-exactly, and bad input gives errors naming file, frame and field.

use std::path::{Path, PathBuf};

use dmcf_data::format::{decode_file_bytes, decode_frames, encode_file_bytes, encode_frames};
use dmcf_data::{read_frames, write_frames, DataError, Frame};
use rand::{Rng, SeedableRng};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/msgpack").join(name)
}

fn reference() -> Vec<Frame> {
    read_frames(&fixture("sim_0000_00.msgpack.zst")).unwrap()
}

fn as_f32(v: &Value) -> f32 {
    v.as_f64().unwrap() as f32
}

fn rows(v: &Value) -> Vec<[f32; 3]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let r = r.as_array().unwrap();
            [as_f32(&r[0]), as_f32(&r[1]), as_f32(&r[2])]
        })
        .collect()
}

fn flat(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(as_f32).collect()
}

#[test]
fn reads_the_reference_file_exactly_as_its_json_dump() {
    let frames = reference();
    let json: Value = serde_json::from_str(&std::fs::read_to_string(fixture("sim_0000_00.json")).unwrap()).unwrap();
    let jf = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), jf.len());
    for (f, j) in frames.iter().zip(jf) {
        assert_eq!(f.frame_id, j["frame_id"].as_i64().unwrap());
        assert_eq!(f.scene_id, j["scene_id"].as_str().unwrap());
        assert_eq!(f.pos, rows(&j["pos"]));
        assert_eq!(f.vel, rows(&j["vel"]));
        assert_eq!(f.m, flat(&j["m"]));
        assert_eq!(f.viscosity, flat(&j["viscosity"]));
        let g = flat(&j["grav"]);
        assert_eq!(f.grav, Some([g[0], g[1], g[2]]));
        match j.get("box") {
            Some(b) => {
                let bd = f.boundary.as_ref().unwrap();
                assert_eq!(bd.pos, rows(b));
                assert_eq!(bd.normals, rows(&j["box_normals"]));
            }
            None => assert!(f.boundary.is_none()),
        }
    }
    assert_eq!(frames[0].len(), 50);
}

#[test]
fn encoder_reproduces_the_reference_msgpack_bytes() {
    let compressed = std::fs::read(fixture("sim_0000_00.msgpack.zst")).unwrap();
    let raw = zstd::decode_all(&compressed[..]).unwrap();
    assert_eq!(encode_frames(&reference()), raw);
}

#[test]
fn write_then_read_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let mut frames = reference();
    // Values that a lossy path would change: subnormals, -0.0, extremes.
    frames[1].pos[0] = [f32::MIN_POSITIVE / 4.0, -0.0, f32::MAX];
    frames[1].frame_id = -7;
    let path = dir.path().join("sub/out.msgpack.zst");
    write_frames(&path, &frames).unwrap();
    let back = read_frames(&path).unwrap();
    assert_eq!(back, frames);
    assert_eq!(back[1].pos[0][1].to_bits(), (-0.0f32).to_bits());
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

fn field_error(e: DataError) -> (usize, String, String) {
    match e {
        DataError::Field { frame, field, message, .. } => (frame, field, message),
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn bad_input_names_file_frame_and_field() {
    let file = Path::new("bad.msgpack.zst");
    let good = encode_frames(&reference());

    // Truncated / corrupt zstd.
    let z = encode_file_bytes(&reference(), 3);
    let e = decode_file_bytes(&z[..z.len() / 2], file).unwrap_err();
    assert!(matches!(e, DataError::Zstd { .. }), "{e}");
    assert!(e.to_string().contains("bad.msgpack.zst"));
    assert!(matches!(decode_file_bytes(b"not zstd at all", file).unwrap_err(), DataError::Zstd { .. }));

    // Truncated msgpack.
    assert!(matches!(decode_frames(&good[..good.len() - 10], file).unwrap_err(), DataError::Msgpack { .. }));

    // A missing field.
    let mut frames = reference();
    let mut v = dmcf_data::format::frame_to_value(&frames[2]);
    if let rmpv::Value::Map(m) = &mut v {
        m.retain(|(k, _)| k.as_str() != Some("vel"));
    }
    let mut bytes = Vec::new();
    let list = rmpv::Value::Array(vec![dmcf_data::format::frame_to_value(&frames[0]), v]);
    rmpv::encode::write_value(&mut bytes, &list).unwrap();
    assert_eq!(field_error(decode_frames(&bytes, file).unwrap_err()), (1, "vel".into(), "missing".into()));

    // Mismatched shapes.
    frames[1].vel.pop();
    let (frame, field, msg) = field_error(decode_frames(&encode_frames(&frames), file).unwrap_err());
    assert_eq!((frame, field.as_str()), (1, "vel"));
    assert!(msg.contains("shape"), "{msg}");

    // NaN in positions names the particle.
    let mut frames = reference();
    frames[2].pos[17][1] = f32::NAN;
    let (frame, field, msg) = field_error(decode_frames(&encode_frames(&frames), file).unwrap_err());
    assert_eq!((frame, field.as_str()), (2, "pos"));
    assert!(msg.contains("row 17"), "{msg}");

    // Wrong msgpack types.
    let mut bytes = Vec::new();
    rmpv::encode::write_value(&mut bytes, &rmpv::Value::from(42)).unwrap();
    assert!(matches!(decode_frames(&bytes, file).unwrap_err(), DataError::Format { .. }));
    let mut bytes = Vec::new();
    let f = rmpv::Value::Map(vec![(rmpv::Value::from("pos"), rmpv::Value::from("oops"))]);
    rmpv::encode::write_value(&mut bytes, &rmpv::Value::Array(vec![f])).unwrap();
    let (_, field, _) = field_error(decode_frames(&bytes, file).unwrap_err());
    assert_eq!(field, "pos");

    // A missing file.
    assert!(matches!(read_frames(Path::new("/nonexistent/x.msgpack.zst")).unwrap_err(), DataError::Io { .. }));
}

/// Random bytes and randomly mutated valid files never panic the reader.
#[test]
fn random_and_mutated_input_never_panics() {
    let file = Path::new("fuzz.msgpack.zst");
    let good = encode_frames(&reference());
    let good_z = encode_file_bytes(&reference(), 3);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for _ in 0..3000 {
        let len = rng.gen_range(0..300);
        let bytes: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        let _ = decode_frames(&bytes, file);
        let _ = decode_file_bytes(&bytes, file);
    }
    for round in 0..4000 {
        let mut b = if round % 2 == 0 { good.clone() } else { good_z.clone() };
        for _ in 0..rng.gen_range(1..8) {
            let i = rng.gen_range(0..b.len());
            match rng.gen_range(0..3) {
                0 => b[i] = rng.gen(),
                1 => b.truncate(i.max(1)),
                _ => b.insert(i, rng.gen()),
            }
        }
        let _ = if round % 2 == 0 { decode_frames(&b, file) } else { decode_file_bytes(&b, file) };
    }
}

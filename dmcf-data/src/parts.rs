//! The files of a decomposed rollout: each process writes the frames of the particles it owns,
//! with their ids ([`Frame::id`]); [`merge_parts`] puts them back into the frames of the whole
//! scene, rows in id order, as one process writes them.

use std::path::Path;

use crate::{DataError, Frame};

/// The whole scene's frames from every part's (`parts[r]`: the frames part r wrote, read from
/// `files[r]`, which name the parts in errors). Frame k of every part must have the same frame
/// id; together the parts must hold every id from 0 to N − 1 once. The boundary is the first
/// part's that has one in its first frame.
pub fn merge_parts(parts: &[Vec<Frame>], files: &[&Path]) -> Result<Vec<Frame>, DataError> {
    let err = |r: usize, message: String| DataError::Format { file: files[r].to_path_buf(), message };
    let Some(first) = parts.first() else {
        return Err(DataError::Format { file: Default::default(), message: "no parts to merge".into() });
    };
    let frames = first.len();
    for (r, p) in parts.iter().enumerate() {
        if p.len() != frames {
            return Err(err(r, format!("{} frames, but part 0 has {frames}", p.len())));
        }
    }
    let mut out = Vec::with_capacity(frames);
    for k in 0..frames {
        let n: usize = parts.iter().map(|p| p[k].len()).sum();
        let mut slot: Vec<Option<(usize, usize)>> = vec![None; n];
        for (r, p) in parts.iter().enumerate() {
            let f = &p[k];
            if f.frame_id != first[k].frame_id {
                return Err(err(r, format!("frame {k} has id {}, part 0's has {}", f.frame_id, first[k].frame_id)));
            }
            let ids =
                f.id.as_ref()
                    .ok_or_else(|| err(r, format!("frame {k} has no `id`: not a part of a decomposed rollout")))?;
            for (i, &id) in ids.iter().enumerate() {
                let s = slot.get_mut(id as usize).ok_or_else(|| {
                    err(r, format!("frame {k}: particle id {id} beyond the {n} particles of all parts"))
                })?;
                if s.is_some() {
                    return Err(err(r, format!("frame {k}: particle {id} is in two parts")));
                }
                *s = Some((r, i));
            }
        }
        // n rows and n distinct ids below n: every slot is filled.
        let rows: Vec<(usize, usize)> = slot.into_iter().map(|s| s.expect("n distinct ids below n")).collect();
        let pick = |field: fn(&Frame) -> &[f32]| -> Vec<f32> {
            rows.iter().map(|&(r, i)| field(&parts[r][k]).get(i).copied().unwrap_or(f32::NAN)).collect()
        };
        out.push(Frame {
            frame_id: first[k].frame_id,
            scene_id: first[k].scene_id.clone(),
            pos: rows.iter().map(|&(r, i)| parts[r][k].pos[i]).collect(),
            vel: rows.iter().map(|&(r, i)| parts[r][k].vel[i]).collect(),
            m: pick(|f| &f.m),
            viscosity: pick(|f| &f.viscosity),
            grav: first[k].grav,
            boundary: if k == 0 { parts.iter().find_map(|p| p[0].boundary.clone()) } else { None },
            id: None,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(frame_id: i64, ids: &[u32]) -> Frame {
        Frame {
            frame_id,
            pos: ids.iter().map(|&i| [i as f32, 0.0, 0.0]).collect(),
            vel: ids.iter().map(|&i| [0.0, i as f32, 0.0]).collect(),
            m: ids.iter().map(|&i| 1.0 + i as f32).collect(),
            viscosity: vec![0.0; ids.len()],
            id: Some(ids.to_vec()),
            ..Default::default()
        }
    }

    /// Ids survive the file format (a `<u4` array), and a file without them reads as `None`.
    #[test]
    fn ids_round_trip_through_the_format() {
        use crate::format::{decode_frames, encode_frames};
        let f = part(7, &[5, 0, 9]);
        let back = decode_frames(&encode_frames(std::slice::from_ref(&f)), Path::new("x")).unwrap();
        assert_eq!(back[0].id, Some(vec![5, 0, 9]));
        let plain = Frame { id: None, ..f };
        assert_eq!(decode_frames(&encode_frames(&[plain]), Path::new("x")).unwrap()[0].id, None);
    }

    #[test]
    fn parts_merge_into_rows_in_id_order() {
        let files = [Path::new("a"), Path::new("b")];
        let parts = vec![vec![part(0, &[3, 0]), part(1, &[0])], vec![part(0, &[1, 2]), part(1, &[3, 2, 1])]];
        let whole = merge_parts(&parts, &files).unwrap();
        assert_eq!(whole.len(), 2);
        for f in &whole {
            assert_eq!(f.pos.iter().map(|p| p[0]).collect::<Vec<_>>(), [0.0, 1.0, 2.0, 3.0]);
            assert_eq!(f.m, [1.0, 2.0, 3.0, 4.0]);
            assert!(f.id.is_none());
        }
    }

    #[test]
    fn duplicated_missing_or_unnumbered_rows_are_errors_naming_the_part() {
        let files = [Path::new("a.part"), Path::new("b.part")];
        let dup = vec![vec![part(0, &[0, 1])], vec![part(0, &[1])]];
        assert!(merge_parts(&dup, &files).unwrap_err().to_string().contains("particle 1 is in two parts"));
        let gap = vec![vec![part(0, &[0, 3])], vec![part(0, &[1])]];
        assert!(merge_parts(&gap, &files).unwrap_err().to_string().contains("beyond the 3 particles"));
        let mut plain = part(0, &[1]);
        plain.id = None;
        let e = merge_parts(&[vec![part(0, &[0])], vec![plain]], &files).unwrap_err().to_string();
        assert!(e.starts_with("b.part") && e.contains("no `id`"), "{e}");
        let short = vec![vec![part(0, &[0]), part(1, &[0])], vec![part(0, &[1])]];
        assert!(merge_parts(&short, &files).is_err());
    }
}

//! Import of a raisimGymTorch PPO checkpoint (`full_<iteration>.pt`, written by `torch.save`)
//! into a [`PolicySnapshot`], so the reference's released policies run in this project.
//!
//! The checkpoint is a zip holding `<name>/data.pkl` (read by the safe pickle reader's torch
//! subset, never executed) and one raw little-endian storage per tensor in `<name>/data/<key>`.
//! Used: `actor_architecture_state_dict` (`architecture.{0,2,4}.{weight,bias}`, PyTorch's
//! `[out, in]` weights, transposed into this project's `[in × out]`),
//! `actor_distribution_state_dict.std` and `critic_architecture_state_dict`; the optimiser
//! state is ignored.

use crate::io::pickle::{parse_torch, TorchTensor, Value};
use crate::rl::checkpoint::PolicySnapshot;
use crate::rl::policy::PolicyLayout;
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

/// A tensor read from a checkpoint: shape and values (row-major, as f64).
#[derive(Clone, Debug, PartialEq)]
pub struct TensorData {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub values: Vec<f64>,
}

/// Every tensor of a `torch.save` zip whose top level is a dict of state dicts, named
/// `<state dict>/<parameter>` (e.g. `actor_architecture_state_dict/architecture.0.weight`).
pub fn read_torch_tensors(path: &Path) -> anyhow::Result<HashMap<String, TensorData>> {
    let file = path.display().to_string();
    let bytes = crate::io::input::read_input(path, crate::io::input::MAX_ARCHIVE_BYTES)
        .map_err(|e| anyhow::anyhow!("{file}: cannot read: {e}"))?;
    torch_tensors_from_bytes(bytes, &file)
}

/// As [`read_torch_tensors`], from the bytes of a `torch.save` zip; `file` names it in errors.
pub fn torch_tensors_from_bytes(
    bytes: Vec<u8>,
    file: &str,
) -> anyhow::Result<HashMap<String, TensorData>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
        .map_err(|e| anyhow::anyhow!("{file}: not a torch.save zip: {e}"))?;
    let pkl_name = zip
        .file_names()
        .find(|n| n.ends_with("/data.pkl") || *n == "data.pkl")
        .map(str::to_string)
        .ok_or_else(|| anyhow::anyhow!("{file}: no data.pkl inside, expected a torch.save zip"))?;
    let prefix = pkl_name.trim_end_matches("data.pkl").to_string();
    let pkl = read_member(&mut zip, &pkl_name).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    let top = parse_torch(&pkl).map_err(|e| anyhow::anyhow!("{file}: {pkl_name}: {e}"))?;
    let Value::Dict(groups) = top else {
        anyhow::bail!("{file}: {pkl_name}: expected a dict of state dicts at the top");
    };
    let mut out = HashMap::new();
    for (group, value) in groups {
        let (Value::Str(group), Value::Dict(items)) = (group, value) else {
            continue;
        };
        for (name, v) in items {
            let (Value::Str(name), Value::Tensor(t)) = (name, v) else {
                continue;
            };
            let storage = format!("{prefix}data/{}", t.key);
            let raw =
                read_member(&mut zip, &storage).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
            let values = tensor_values(&t, &raw)
                .map_err(|m| anyhow::anyhow!("{file}: {group}.{name}: {m}"))?;
            out.insert(
                format!("{group}/{name}"),
                TensorData {
                    shape: t.shape.clone(),
                    values,
                },
            );
        }
    }
    Ok(out)
}

/// The most one member of a checkpoint zip may decompress to (256 MiB; a released policy's
/// largest storage is under 1 MB).
const MAX_MEMBER_BYTES: u64 = 256 << 20;

/// The most elements one tensor may have (2²⁸, 2 GB of f64).
const MAX_TENSOR_ELEMENTS: usize = 1 << 28;

/// Reads member `name` of the zip, refusing one that decompresses past [`MAX_MEMBER_BYTES`].
fn read_member(
    zip: &mut zip::ZipArchive<std::io::Cursor<Vec<u8>>>,
    name: &str,
) -> Result<Vec<u8>, String> {
    let entry = zip.by_name(name).map_err(|e| format!("{name}: {e}"))?;
    let mut out = Vec::new();
    entry
        .take(MAX_MEMBER_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("{name}: cannot decompress: {e}"))?;
    if out.len() as u64 > MAX_MEMBER_BYTES {
        return Err(format!(
            "{name}: decompresses to more than {MAX_MEMBER_BYTES} bytes"
        ));
    }
    Ok(out)
}

/// The values of tensor `t` from its storage bytes (row-major, any strides). The view must lie
/// inside the storage (checked before anything is allocated).
fn tensor_values(t: &TorchTensor, raw: &[u8]) -> Result<Vec<f64>, String> {
    let size = t.dtype.size;
    if t.shape.len() != t.stride.len() {
        return Err(format!(
            "{} dimensions but {} strides",
            t.shape.len(),
            t.stride.len()
        ));
    }
    let n = t
        .shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n <= MAX_TENSOR_ELEMENTS)
        .ok_or_else(|| {
            format!(
                "shape {:?}: more than {MAX_TENSOR_ELEMENTS} elements",
                t.shape
            )
        })?;
    if n > 0 {
        // The last element the view reaches: offset + Σ (len − 1) · stride.
        let last = t
            .shape
            .iter()
            .zip(&t.stride)
            .try_fold(t.offset, |acc, (&len, &stride)| {
                (len - 1)
                    .checked_mul(stride)
                    .and_then(|x| acc.checked_add(x))
            });
        let fits = last
            .and_then(|l| l.checked_add(1))
            .and_then(|e| e.checked_mul(size))
            .is_some_and(|bytes| bytes <= raw.len());
        if !fits {
            return Err(format!(
                "shape {:?} with strides {:?} at offset {} reaches past the storage of {} bytes",
                t.shape,
                t.stride,
                t.offset,
                raw.len()
            ));
        }
    }
    let read = |i: usize| -> Result<f64, String> {
        let b = raw
            .get(i * size..(i + 1) * size)
            .ok_or_else(|| format!("storage of {} bytes ends before element {i}", raw.len()))?;
        Ok(match size {
            4 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            8 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
            _ => return Err(format!("unsupported element size {size}")),
        })
    };
    let n: usize = t.shape.iter().product();
    let mut out = Vec::with_capacity(n);
    for flat in 0..n {
        let mut rest = flat;
        let mut at = t.offset;
        for (&len, &stride) in t.shape.iter().zip(&t.stride).rev() {
            at += (rest % len) * stride;
            rest /= len;
        }
        out.push(read(at)?);
    }
    Ok(out)
}

/// The actor-critic of a raisimGymTorch checkpoint as a snapshot for `obs_dim` observations
/// and `act_dim` actions (hidden 128-128, as the reference), without observation statistics.
pub fn import_raisim_gym_policy(
    path: &Path,
    obs_dim: usize,
    act_dim: usize,
) -> anyhow::Result<PolicySnapshot> {
    let tensors = read_torch_tensors(path)?;
    let layout = PolicyLayout::new(obs_dim, act_dim, &[128, 128]);
    let mut params = vec![0.0f32; layout.len];
    let file = path.display();
    let get = |name: &str, shape: &[usize]| -> anyhow::Result<&TensorData> {
        let t = tensors
            .get(name)
            .ok_or_else(|| anyhow::anyhow!("{file}: no tensor {name}"))?;
        anyhow::ensure!(
            t.shape == shape,
            "{file}: {name} has shape {:?}, expected {shape:?}",
            t.shape
        );
        Ok(t)
    };
    for (group, layers) in [
        ("actor_architecture_state_dict", &layout.actor),
        ("critic_architecture_state_dict", &layout.critic),
    ] {
        for (k, l) in layers.iter().enumerate() {
            let w = get(
                &format!("{group}/architecture.{}.weight", 2 * k),
                &[l.outputs, l.inputs],
            )?;
            for o in 0..l.outputs {
                for i in 0..l.inputs {
                    params[l.offset + i * l.outputs + o] = w.values[o * l.inputs + i] as f32;
                }
            }
            let b = get(
                &format!("{group}/architecture.{}.bias", 2 * k),
                &[l.outputs],
            )?;
            for o in 0..l.outputs {
                params[l.bias_offset() + o] = b.values[o] as f32;
            }
        }
    }
    let std = get("actor_distribution_state_dict/std", &[act_dim])?;
    for (p, v) in params[layout.std_offset..].iter_mut().zip(&std.values) {
        *p = *v as f32;
    }
    let snapshot = PolicySnapshot {
        layout,
        params,
        normalizer: None,
    };
    // The same check a policy file gets when it is read: no policy is written that eval refuses.
    snapshot
        .validate()
        .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    Ok(snapshot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn unicode(out: &mut Vec<u8>, s: &str) {
        out.push(b'X');
        out.extend((s.len() as u32).to_le_bytes());
        out.extend(s.as_bytes());
    }

    /// A hand-written `torch.save` pickle: {'g': OrderedDict(w = a 2×3 double tensor viewed with
    /// strides (1, 2) into storage '0')}.
    fn checkpoint_pickle() -> Vec<u8> {
        let mut p = vec![0x80, 2, b'}'];
        unicode(&mut p, "g");
        p.extend(b"ccollections\nOrderedDict\n)R");
        unicode(&mut p, "w");
        p.extend(b"ctorch._utils\n_rebuild_tensor_v2\n((");
        unicode(&mut p, "storage");
        p.extend(b"ctorch\nDoubleStorage\n");
        unicode(&mut p, "0");
        unicode(&mut p, "cpu");
        p.extend([b'K', 6, b't', b'Q', b'K', 0]);
        p.extend([b'K', 2, b'K', 3, 0x86, b'K', 1, b'K', 2, 0x86, 0x89]);
        p.extend(b"ccollections\nOrderedDict\n)Rt");
        p.extend(b"Rss.");
        p
    }

    #[test]
    fn a_torch_zip_is_read_with_shapes_and_strides() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("full_1.pt");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        let opts = zip::write::FileOptions::default();
        zip.start_file("archive/data.pkl", opts).unwrap();
        zip.write_all(&checkpoint_pickle()).unwrap();
        zip.start_file("archive/data/0", opts).unwrap();
        for v in 0..6 {
            zip.write_all(&(v as f64).to_le_bytes()).unwrap();
        }
        zip.finish().unwrap();
        let t = read_torch_tensors(&path).unwrap();
        let w = &t["g/w"];
        assert_eq!(w.shape, vec![2, 3]);
        assert_eq!(w.values, vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0]);
    }

    #[test]
    fn tensor_views_past_their_storage_or_overflowing_are_refused_before_allocating() {
        let dtype = crate::io::pickle::Dtype {
            kind: b'f',
            size: 8,
            little_endian: true,
        };
        let view = |shape: Vec<usize>, stride: Vec<usize>| TorchTensor {
            key: "0".into(),
            dtype,
            offset: 0,
            shape,
            stride,
        };
        let raw = [0u8; 48];
        assert_eq!(
            tensor_values(&view(vec![2, 3], vec![3, 1]), &raw)
                .unwrap()
                .len(),
            6
        );
        for (shape, stride) in [
            (vec![1 << 40, 1 << 40], vec![1, 1]),
            (vec![1000], vec![1]),
            (vec![2, 3], vec![usize::MAX, 1]),
            (vec![2], vec![1, 1]),
        ] {
            assert!(
                tensor_values(&view(shape.clone(), stride), &raw).is_err(),
                "{shape:?}"
            );
        }
    }

    #[test]
    fn torch_globals_are_refused_in_joblib_files_and_bad_views_are_named() {
        let e = crate::io::pickle::parse_joblib(&checkpoint_pickle()).unwrap_err();
        assert!(e.to_string().contains("collections.OrderedDict"), "{e}");
        let mut bad = checkpoint_pickle();
        // Claim a storage of 5 elements: the view reaches element 5.
        let at = bad.windows(2).position(|w| w == [b'K', 6]).unwrap();
        bad[at + 1] = 5;
        let e = parse_torch(&bad).unwrap_err();
        assert!(e.to_string().contains("reaches element 5"), "{e}");
    }
}

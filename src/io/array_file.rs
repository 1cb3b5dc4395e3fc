//! Named numeric arrays read from a numpy `.npz` archive or a joblib pickle, chosen by content.
//!
//! Every array is converted to f64 (float and integer dtypes are accepted) and kept with its
//! shape; errors name the file and the array. The reference release's label pickles are dicts
//! keyed by object id holding per-object arrays; they are stacked over objects in file order and
//! given a `label_object_id` column, exactly as the release's npz files are laid out.

use crate::io::array::Array;
use crate::io::pickle::{parse_joblib, Value};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// An error reading an array file, naming the file and the array (or `archive`).
#[derive(Debug, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct ArrayError {
    /// The file.
    pub file: String,
    /// The array (or `archive`).
    pub field: String,
    /// What went wrong / what was expected.
    pub message: String,
}

/// All arrays of a file by name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArrayFile {
    /// The file the arrays came from (for error messages).
    pub file: String,
    /// Arrays by name.
    pub arrays: BTreeMap<String, Array>,
    /// Lists of strings (or integers, written as decimals) by name: label metadata, e.g. the
    /// HO3D frames of the ContactOpt pickles' `train_list` / `test_list`, stacked over objects
    /// like the arrays.
    pub texts: BTreeMap<String, Vec<String>>,
}

impl ArrayFile {
    /// Reads every array of an npz archive or a joblib pickle (recognised by its first bytes).
    pub fn read(path: &Path) -> Result<Self, ArrayError> {
        let file = path.display().to_string();
        let bytes = crate::io::input::read_input(path, crate::io::input::MAX_ARCHIVE_BYTES)
            .map_err(|e| ArrayError {
                file: file.clone(),
                field: "archive".into(),
                message: format!("cannot read: {e}"),
            })?;
        Self::from_bytes(&bytes, &file)
    }

    /// Parses npz or joblib-pickle bytes; `file` names the source in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Self, ArrayError> {
        match bytes {
            [b'P', b'K', ..] => Self::from_npz_bytes(bytes, file),
            [0x80, 2 | 3, ..] => Self::from_pickle_bytes(bytes, file),
            _ => Err(ArrayError {
                file: file.to_string(),
                field: "archive".into(),
                message: "unknown format: expected an npz (zip) archive or a joblib pickle \
                          (protocol 2/3)"
                    .into(),
            }),
        }
    }

    /// Parses the arrays of a joblib pickle: a dict of arrays, or a dict keyed by object id of
    /// dicts of arrays (stacked over objects, plus a `label_object_id` column).
    pub fn from_pickle_bytes(bytes: &[u8], file: &str) -> Result<Self, ArrayError> {
        let err = |message: String| ArrayError {
            file: file.to_string(),
            field: "archive".into(),
            message,
        };
        let value = parse_joblib(bytes).map_err(|e| err(e.to_string()))?;
        let Value::Dict(top) = value else {
            return Err(err("top-level value is not a dict".into()));
        };
        let mut arrays = BTreeMap::new();
        let mut texts: BTreeMap<String, Vec<String>> = BTreeMap::new();
        let mut ids: Vec<f64> = Vec::new();
        for (key, value) in top {
            match (key, value) {
                (Value::Str(name), Value::Array(a)) => {
                    arrays.insert(name, a);
                }
                (Value::Int(id), Value::Dict(fields)) => {
                    let mut rows = None;
                    for (k, v) in fields {
                        let (name, a) = match (k, v) {
                            (Value::Str(name), Value::Array(a)) => (name, a),
                            (Value::Str(name), Value::List(items)) => {
                                let strings = items
                                    .into_iter()
                                    .map(|i| match i {
                                        Value::Str(s) => Ok(s),
                                        Value::Int(k) => Ok(k.to_string()),
                                        other => Err(err(format!(
                                            "object {id}: {name}: expected a list of strings or integers, found {other:?}"
                                        ))),
                                    })
                                    .collect::<Result<Vec<String>, ArrayError>>()?;
                                texts.entry(name).or_default().extend(strings);
                                continue;
                            }
                            _ => {
                                return Err(err(format!(
                                    "object {id}: expected string keys with array or string-list values"
                                )))
                            }
                        };
                        if *rows.get_or_insert(a.rows()) != a.rows() {
                            return Err(ArrayError {
                                file: file.to_string(),
                                field: name,
                                message: format!(
                                    "object {id}: row count differs from its other arrays"
                                ),
                            });
                        }
                        stack_onto(&mut arrays, name, a).map_err(|(field, message)| {
                            ArrayError {
                                file: file.to_string(),
                                field,
                                message: format!("object {id}: {message}"),
                            }
                        })?;
                    }
                    ids.extend(std::iter::repeat_n(id as f64, rows.unwrap_or(0)));
                }
                (k, _) => {
                    return Err(err(format!(
                        "top-level key {k:?}: expected array names or object ids"
                    )))
                }
            }
        }
        if !ids.is_empty() {
            arrays.insert(
                "label_object_id".into(),
                Array {
                    shape: vec![ids.len()],
                    data: ids,
                },
            );
        }
        Ok(Self {
            file: file.to_string(),
            arrays,
            texts,
        })
    }

    /// Parses npz bytes; `file` names the source in errors. The archive may decompress to at
    /// most [`MAX_DECOMPRESSED_BYTES`].
    pub fn from_npz_bytes(bytes: &[u8], file: &str) -> Result<Self, ArrayError> {
        Self::from_npz_bytes_within(bytes, file, MAX_DECOMPRESSED_BYTES)
    }

    fn from_npz_bytes_within(bytes: &[u8], file: &str, limit: u64) -> Result<Self, ArrayError> {
        let err = |field: &str, message: String| ArrayError {
            file: file.to_string(),
            field: field.to_string(),
            message,
        };
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
            .map_err(|e| err("archive", format!("not a valid npz (zip) archive: {e}")))?;
        let mut arrays = BTreeMap::new();
        let mut total = 0u64;
        for i in 0..zip.len() {
            let mut entry = zip
                .by_index(i)
                .map_err(|e| err("archive", format!("entry {i}: {e}")))?;
            let entry_name = entry.name().to_string();
            let Some(name) = entry_name.strip_suffix(".npy") else {
                continue;
            };
            let name = name.to_string();
            let mut buf = Vec::new();
            let left = limit - total;
            (&mut entry)
                .take(left + 1)
                .read_to_end(&mut buf)
                .map_err(|e| err(&name, format!("cannot decompress: {e}")))?;
            if buf.len() as u64 > left {
                return Err(err(
                    &name,
                    format!("the archive decompresses to more than the {limit} bytes it may hold"),
                ));
            }
            total += buf.len() as u64;
            let array = parse_npy(&buf).map_err(|m| err(&name, m))?;
            arrays.insert(name, array);
        }
        Ok(Self {
            file: file.to_string(),
            arrays,
            texts: BTreeMap::new(),
        })
    }

    /// The array `name`, or an error naming it.
    pub fn get(&self, name: &str) -> Result<&Array, ArrayError> {
        self.arrays.get(name).ok_or_else(|| ArrayError {
            file: self.file.clone(),
            field: name.to_string(),
            message: "missing array".into(),
        })
    }

    /// The array `name`, checked to have `rows` rows of `row_len` values.
    pub fn get_shaped(
        &self,
        name: &str,
        rows: usize,
        row_len: usize,
    ) -> Result<&Array, ArrayError> {
        let a = self.get(name)?;
        if a.rows() != rows || a.row_len() != row_len || a.data.len() != rows * row_len {
            return Err(ArrayError {
                file: self.file.clone(),
                field: name.to_string(),
                message: format!("expected shape ({rows}, {row_len}), got {:?}", a.shape),
            });
        }
        Ok(a)
    }
}

/// Appends `a` along axis 0 to the array `name` (created if absent); errors name the field.
fn stack_onto(
    arrays: &mut BTreeMap<String, Array>,
    name: String,
    a: Array,
) -> Result<(), (String, String)> {
    match arrays.get_mut(&name) {
        None => {
            let shape = if a.shape.is_empty() { vec![1] } else { a.shape };
            arrays.insert(
                name,
                Array {
                    shape,
                    data: a.data,
                },
            );
        }
        Some(acc) => {
            if acc.shape[1..] != a.shape.get(1..).unwrap_or(&[])[..] {
                return Err((
                    name,
                    format!("shape {:?} does not stack onto {:?}", a.shape, acc.shape),
                ));
            }
            acc.shape[0] += a.rows();
            acc.data.extend(a.data);
        }
    }
    Ok(())
}

/// The most an npz archive may decompress to (all members together): 512 MiB, far above any
/// label or motion-target file (the largest reference file is a few MB), far below this
/// machine's memory.
pub const MAX_DECOMPRESSED_BYTES: u64 = 512 << 20;

/// `data` laid out in Fortran order (first index fastest) for `shape`, rearranged into C order
/// (last index fastest), the order [`Array`] holds.
fn fortran_to_c_order(data: &[f64], shape: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; shape.len()];
    for _ in 0..data.len() {
        let mut offset = 0;
        let mut stride = 1;
        for (i, d) in index.iter().zip(shape) {
            offset += i * stride;
            stride *= d;
        }
        out.push(data[offset]);
        // The next C-order index: the last dimension counts fastest.
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
    out
}

/// The header length an npy declares (2 bytes in version 1, 4 in versions 2 and 3) fits in the
/// member: the npy reader allocates the declared length before reading it.
fn check_npy_header_length(buf: &[u8]) -> Result<(), String> {
    let declared = match (buf.get(6), buf.get(8..12)) {
        (Some(1), Some(b)) => u16::from_le_bytes([b[0], b[1]]) as usize + 10,
        (Some(2 | 3), Some(b)) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize + 12,
        _ => return Ok(()), // not an npy at all: the reader says so
    };
    if declared > buf.len() {
        return Err(format!(
            "invalid npy header: it declares {declared} bytes of header in a member of {} bytes",
            buf.len()
        ));
    }
    Ok(())
}

fn parse_npy(buf: &[u8]) -> Result<Array, String> {
    use npyz::{DType, TypeChar};
    check_npy_header_length(buf)?;
    let npy = npyz::NpyFile::new(buf).map_err(|e| format!("invalid npy header: {e}"))?;
    let shape = npy
        .shape()
        .iter()
        .map(|&d| usize::try_from(d).map_err(|_| format!("dimension {d} is too large")))
        .collect::<Result<Vec<usize>, String>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| format!("shape {shape:?}: the element count overflows"))?;
    let fortran = npy.order() == npyz::Order::Fortran;
    let DType::Plain(ts) = npy.dtype() else {
        return Err(format!(
            "unsupported dtype {:?}: expected a plain numeric dtype",
            npy.dtype()
        ));
    };
    // The data cannot be longer than the member: refuse a header that declares more before
    // anything is allocated for it.
    let needed = count.checked_mul(ts.num_bytes().unwrap_or(1));
    if needed.is_none_or(|n| n > buf.len()) {
        return Err(format!(
            "shape {shape:?} of {ts} needs more bytes than the {}-byte member holds",
            buf.len()
        ));
    }
    let data: Vec<f64> = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 8) => npy.into_vec::<f64>().map_err(|e| e.to_string())?,
        (TypeChar::Float, 4) => npy
            .into_vec::<f32>()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(f64::from)
            .collect(),
        (TypeChar::Int, 4) => npy
            .into_vec::<i32>()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(f64::from)
            .collect(),
        (TypeChar::Int, 8) => npy
            .into_vec::<i64>()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        (TypeChar::Uint, 1) | (TypeChar::Bool, 1) => npy
            .into_vec::<u8>()
            .map_err(|e| e.to_string())?
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => {
            return Err(format!(
                "unsupported dtype {ts}: expected f4, f8, i4, i8, u1 or bool"
            ))
        }
    };
    if data.len() != count {
        return Err(format!(
            "truncated data: expected {count} values, got {}",
            data.len()
        ));
    }
    let data = if fortran {
        fortran_to_c_order(&data, &shape)
    } else {
        data
    };
    Ok(Array { shape, data })
}

/// Serialises one array as `.npy` bytes (format 1.0), as `<f8`, or `<i4` when `as_int32`.
fn npy_bytes(a: &Array, as_int32: bool) -> Vec<u8> {
    let shape = match a.shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", a.shape[0]),
        _ => format!(
            "({})",
            a.shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let descr = if as_int32 { "<i4" } else { "<f8" };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for &v in &a.data {
        if as_int32 {
            out.extend((v as i32).to_le_bytes());
        } else {
            out.extend(v.to_le_bytes());
        }
    }
    out
}

impl ArrayFile {
    /// Writes the arrays as a compressed `.npz` readable by numpy, atomically (temporary file,
    /// then rename). Arrays named in `int32_fields` are stored as `<i4`, the rest as `<f8`.
    pub fn write_npz(&self, path: &Path, int32_fields: &[&str]) -> std::io::Result<()> {
        use std::io::Write;
        let tmp = path.with_extension("npz.tmp");
        {
            let file = std::fs::File::create(&tmp)?;
            let mut zip = zip::ZipWriter::new(file);
            let options = zip::write::FileOptions::default()
                .compression_method(zip::CompressionMethod::Deflated);
            for (name, a) in &self.arrays {
                zip.start_file(format!("{name}.npy"), options)?;
                zip.write_all(&npy_bytes(a, int32_fields.contains(&name.as_str())))?;
            }
            zip.finish()?.sync_all()?;
        }
        std::fs::rename(&tmp, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_write_read_round_trip_keeps_values_and_shapes() {
        let mut f = ArrayFile::default();
        f.arrays.insert(
            "x".into(),
            Array {
                shape: vec![2, 3],
                data: vec![0.5, -1.0, 2.0, 1e-300, f64::MAX, 3.0],
            },
        );
        f.arrays.insert(
            "ids".into(),
            Array {
                shape: vec![2],
                data: vec![1.0, 21.0],
            },
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npz");
        f.write_npz(&p, &["ids"]).unwrap();
        let back = ArrayFile::read(&p).unwrap();
        assert_eq!(back.arrays, f.arrays);
    }

    #[test]
    fn fortran_order_arrays_are_read_in_their_own_order() {
        // A 2 × 3 × 2 array: C order holds 0..12; its Fortran-order bytes hold element
        // (i, j, k) at i + 2j + 6k.
        let shape = [2usize, 3, 2];
        let c: Vec<f64> = (0..12).map(f64::from).collect();
        let mut f = vec![0.0; 12];
        for i in 0..2 {
            for j in 0..3 {
                for k in 0..2 {
                    f[i + 2 * j + 6 * k] = c[i * 6 + j * 2 + k];
                }
            }
        }
        let mut header =
            "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3, 2), }".to_string();
        while !(10 + header.len() + 1).is_multiple_of(64) {
            header.push(' ');
        }
        header.push('\n');
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        npy.extend((header.len() as u16).to_le_bytes());
        npy.extend(header.as_bytes());
        for v in &f {
            npy.extend(v.to_le_bytes());
        }
        let a = parse_npy(&npy).unwrap();
        assert_eq!(a.shape, shape.to_vec());
        assert_eq!(a.data, c);
    }

    #[test]
    fn a_header_length_beyond_the_member_is_refused_before_the_reader_allocates_it() {
        for (version, len) in [(1u8, vec![0xF0, 0xFF]), (2, vec![0xF0, 0xFF, 0xFF, 0xFF])] {
            let mut npy = b"\x93NUMPY".to_vec();
            npy.extend([version, 0]);
            npy.extend(len);
            npy.extend(b"{'descr'");
            let e = parse_npy(&npy).unwrap_err();
            assert!(
                e.contains("declares") && e.contains("bytes of header"),
                "{e}"
            );
        }
    }

    #[test]
    fn headers_beyond_their_data_and_decompression_bombs_are_refused_before_allocating() {
        // A 150-byte npy that declares 2³⁰ doubles: refused from its header.
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1073741824,), }";
        let pad = 64 - (10 + header.len() + 1) % 64;
        let header = format!("{header}{}\n", " ".repeat(pad));
        npy.extend((header.len() as u16).to_le_bytes());
        npy.extend(header.as_bytes());
        npy.extend([0u8; 8]);
        let e = parse_npy(&npy).unwrap_err();
        assert!(e.contains("needs more bytes"), "{e}");
        // A shape whose element count overflows.
        let header =
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 16), }";
        let pad = 64 - (10 + header.len() + 1) % 64;
        let header = format!("{header}{}\n", " ".repeat(pad));
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        npy.extend((header.len() as u16).to_le_bytes());
        npy.extend(header.as_bytes());
        let e = parse_npy(&npy).unwrap_err();
        assert!(e.contains("overflows"), "{e}");
        // 80 kB of zeros compress to a few hundred bytes: over a 4 kB limit, refused.
        let mut f = ArrayFile::default();
        f.arrays.insert(
            "zeros".into(),
            Array {
                shape: vec![10_000],
                data: vec![0.0; 10_000],
            },
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("z.npz");
        f.write_npz(&p, &[]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let e = ArrayFile::from_npz_bytes_within(&bytes, "z.npz", 4096).unwrap_err();
        assert_eq!(e.field, "zeros");
        assert!(e.message.contains("4096 bytes"), "{}", e.message);
        assert!(ArrayFile::from_npz_bytes(&bytes, "z.npz").is_ok());
    }

    #[test]
    fn unknown_formats_and_random_bytes_are_errors_not_panics() {
        assert!(ArrayFile::from_bytes(b"hello", "x").is_err());
        let mut f = ArrayFile::default();
        f.arrays.insert(
            "x".into(),
            Array {
                shape: vec![4],
                data: vec![1.0, 2.0, 3.0, 4.0],
            },
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npz");
        f.write_npz(&p, &[]).unwrap();
        let good = std::fs::read(&p).unwrap();
        for n in 0..good.len() {
            assert!(
                ArrayFile::from_bytes(&good[..n], "t").is_err(),
                "prefix {n}"
            );
        }
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..3000 {
            let mut s = good.clone();
            for _ in 0..1 + next() % 3 {
                let i = (next() as usize) % s.len();
                s[i] = next() as u8;
            }
            let _ = ArrayFile::from_bytes(&s, "t");
        }
    }
}

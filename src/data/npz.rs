//! Reading numpy `.npz` archives into named f64 arrays.
//!
//! Every array is converted to f64 (float and integer dtypes are accepted) and kept with its
//! shape; errors name the file and the array.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// A numeric array from an npz file, converted to f64, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    /// Shape (numpy order).
    pub shape: Vec<usize>,
    /// Values, row-major (C order).
    pub data: Vec<f64>,
}

impl Array {
    /// Number of rows (first dimension; 1 for a scalar).
    pub fn rows(&self) -> usize {
        self.shape.first().copied().unwrap_or(1)
    }

    /// Number of values per row.
    pub fn row_len(&self) -> usize {
        self.shape.iter().skip(1).product()
    }

    /// Row `i` as a slice.
    pub fn row(&self, i: usize) -> &[f64] {
        let n = self.row_len();
        &self.data[i * n..(i + 1) * n]
    }
}

/// An error reading an npz file, naming the file and the array.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct NpzError {
    /// The file.
    pub file: String,
    /// The array (or `archive`).
    pub field: String,
    /// What went wrong / what was expected.
    pub message: String,
}

/// All arrays of an npz file by name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Npz {
    /// The file the arrays came from (for error messages).
    pub file: String,
    /// Arrays by name.
    pub arrays: BTreeMap<String, Array>,
}

impl Npz {
    /// Reads every array of an npz file.
    pub fn read(path: &Path) -> Result<Self, NpzError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| NpzError {
            file: file.clone(),
            field: "archive".into(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_bytes(&bytes, &file)
    }

    /// Parses npz bytes; `file` names the source in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Self, NpzError> {
        let err = |field: &str, message: String| NpzError {
            file: file.to_string(),
            field: field.to_string(),
            message,
        };
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
            .map_err(|e| err("archive", format!("not a valid npz (zip) archive: {e}")))?;
        let mut arrays = BTreeMap::new();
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
            entry
                .read_to_end(&mut buf)
                .map_err(|e| err(&name, format!("cannot decompress: {e}")))?;
            let array = parse_npy(&buf).map_err(|m| err(&name, m))?;
            arrays.insert(name, array);
        }
        Ok(Self {
            file: file.to_string(),
            arrays,
        })
    }

    /// The array `name`, or an error naming it.
    pub fn get(&self, name: &str) -> Result<&Array, NpzError> {
        self.arrays.get(name).ok_or_else(|| NpzError {
            file: self.file.clone(),
            field: name.to_string(),
            message: "missing array".into(),
        })
    }

    /// The array `name`, checked to have `rows` rows of `row_len` values.
    pub fn get_shaped(&self, name: &str, rows: usize, row_len: usize) -> Result<&Array, NpzError> {
        let a = self.get(name)?;
        if a.rows() != rows || a.row_len() != row_len || a.data.len() != rows * row_len {
            return Err(NpzError {
                file: self.file.clone(),
                field: name.to_string(),
                message: format!("expected shape ({rows}, {row_len}), got {:?}", a.shape),
            });
        }
        Ok(a)
    }
}

fn parse_npy(buf: &[u8]) -> Result<Array, String> {
    use npyz::{DType, TypeChar};
    let npy = npyz::NpyFile::new(buf).map_err(|e| format!("invalid npy header: {e}"))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let count: usize = shape.iter().product();
    let DType::Plain(ts) = npy.dtype() else {
        return Err(format!(
            "unsupported dtype {:?}: expected a plain numeric dtype",
            npy.dtype()
        ));
    };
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
    Ok(Array { shape, data })
}

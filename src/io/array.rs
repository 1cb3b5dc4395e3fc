//! A numeric array: shape and f64 values, row-major, as read from npy, npz and pickle files.

/// A numeric array converted to f64, row-major (C order), with its numpy shape.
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

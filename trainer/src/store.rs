//! Compact storage of many feature rows: only the non-zero values of each row (one to two
//! hundred of 1,644 in an egocentric row), so a cycle's or an imitation chunk's samples take a tenth of the memory and
//! are expanded to dense rows only for the minibatch being trained on.

use crate::model::SparseRow;

/// Feature rows, back to back, stored sparsely.
#[derive(Clone, Debug, Default)]
pub struct RowStore {
    offsets: Vec<usize>,
    index: Vec<u16>,
    value: Vec<f32>,
}

impl RowStore {
    /// Rows held.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// Removes every row, keeping the storage.
    pub fn clear(&mut self) {
        self.offsets.clear();
        self.index.clear();
        self.value.clear();
    }

    /// Appends a row given by its non-zero values.
    pub fn push(&mut self, row: &SparseRow) {
        self.index.extend_from_slice(&row.index);
        self.value.extend_from_slice(&row.value);
        self.offsets.push(self.index.len());
    }

    /// Appends a dense row, but for its values of `unread` (see
    /// [`crate::model::folded_inputs`]).
    pub fn push_dense(&mut self, row: &[f32], unread: std::ops::Range<usize>) {
        crate::model::for_each_read(row, unread, |i, v| {
            self.index.push(i as u16);
            self.value.push(v);
        });
        self.offsets.push(self.index.len());
    }

    fn range(&self, i: usize) -> std::ops::Range<usize> {
        let start = if i == 0 { 0 } else { self.offsets[i - 1] };
        start..self.offsets[i]
    }

    /// Row `i`'s non-zero values: their indices and values.
    pub fn row(&self, i: usize) -> (&[u16], &[f32]) {
        let r = self.range(i);
        (&self.index[r.clone()], &self.value[r])
    }

    /// Writes row `i` into `out` (a dense row, fully overwritten).
    pub fn write_dense(&self, i: usize, out: &mut [f32]) {
        out.fill(0.0);
        let r = self.range(i);
        for (&k, &v) in self.index[r.clone()].iter().zip(&self.value[r]) {
            out[k as usize] = v;
        }
    }

    /// Appends every row of `other`.
    pub fn extend(&mut self, other: &RowStore) {
        let base = self.index.len();
        self.index.extend_from_slice(&other.index);
        self.value.extend_from_slice(&other.value);
        self.offsets.extend(other.offsets.iter().map(|o| o + base));
    }

    /// Bytes held (for reports).
    pub fn bytes(&self) -> usize {
        self.offsets.len() * 8 + self.index.len() * 6
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_come_back_exactly() {
        let a = [0.0, 1.0, 0.0, 0.5];
        let b = [0.0; 4];
        let c = [2.0, 0.0, 0.0, 3.0];
        let mut s = RowStore::default();
        s.push_dense(&a, 0..0);
        let mut sparse = SparseRow::default();
        sparse.set(&b);
        s.push(&sparse);
        let mut t = RowStore::default();
        t.push_dense(&c, 0..0);
        s.extend(&t);
        assert_eq!(s.len(), 3);
        let mut out = [9.0; 4];
        for (i, want) in [a, b, c].iter().enumerate() {
            s.write_dense(i, &mut out);
            assert_eq!(&out, want);
        }
    }
}

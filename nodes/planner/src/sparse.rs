//! A sparse matrix with a fixed pattern: contributions are recorded once as (row, col)
//! pairs in a fixed order; every later assembly writes values in that same order, so the
//! CSC pattern never changes between iterations (Clarabel's in-place data update needs
//! that) and no sorting happens in the hot loop. Written by hand because it is tied to the
//! emission order of the transcription; the storage itself is Clarabel's `CscMatrix`.

use clarabel::algebra::CscMatrix;

/// Fixed-pattern sparse matrix assembled from an ordered stream of contributions.
#[derive(Debug, Clone)]
pub struct PatternMatrix {
    pub rows: usize,
    pub cols: usize,
    /// CSC storage (values overwritten by [`PatternMatrix::assemble`]).
    pub csc: CscMatrix<f64>,
    /// For the k-th contribution, its slot in `csc.nzval`.
    slot: Vec<usize>,
}

impl PatternMatrix {
    /// Build the pattern from the (row, col) of every contribution, in emission order.
    /// Duplicate positions are summed. With `upper_only`, (r, c) with r > c is mirrored to
    /// (c, r) (for the upper triangle of a symmetric matrix, as Clarabel wants P).
    pub fn new(rows: usize, cols: usize, entries: &[(usize, usize)], upper_only: bool) -> Self {
        let pos: Vec<(usize, usize)> = entries
            .iter()
            .map(|&(r, c)| if upper_only && r > c { (c, r) } else { (r, c) })
            .collect();
        let mut unique: Vec<(usize, usize)> = pos.iter().map(|&(r, c)| (c, r)).collect();
        unique.sort_unstable();
        unique.dedup();
        let mut colptr = vec![0usize; cols + 1];
        for &(c, _) in &unique {
            colptr[c + 1] += 1;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        let rowval: Vec<usize> = unique.iter().map(|&(_, r)| r).collect();
        let slot = pos
            .iter()
            .map(|&(r, c)| {
                let range = colptr[c]..colptr[c + 1];
                colptr[c]
                    + rowval[range]
                        .binary_search(&r)
                        .expect("position recorded in the pattern")
            })
            .collect();
        let nnz = rowval.len();
        PatternMatrix {
            rows,
            cols,
            csc: CscMatrix::new(rows, cols, colptr, rowval, vec![0.0; nnz]),
            slot,
        }
    }

    /// Number of contributions the pattern was built from.
    pub fn contributions(&self) -> usize {
        self.slot.len()
    }

    /// Overwrite the values from contributions given in the recorded order.
    pub fn assemble(&mut self, values: &[f64]) {
        debug_assert_eq!(values.len(), self.slot.len());
        self.csc.nzval.iter_mut().for_each(|v| *v = 0.0);
        for (k, &v) in values.iter().enumerate() {
            self.csc.nzval[self.slot[k]] += v;
        }
    }

    /// y += A x.
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        for c in 0..self.cols {
            for k in self.csc.colptr[c]..self.csc.colptr[c + 1] {
                y[self.csc.rowval[k]] += self.csc.nzval[k] * x[c];
            }
        }
    }

    /// y += Aᵀ x.
    pub fn mul_t_add(&self, x: &[f64], y: &mut [f64]) {
        for c in 0..self.cols {
            let mut acc = 0.0;
            for k in self.csc.colptr[c]..self.csc.colptr[c + 1] {
                acc += self.csc.nzval[k] * x[self.csc.rowval[k]];
            }
            y[c] += acc;
        }
    }
}

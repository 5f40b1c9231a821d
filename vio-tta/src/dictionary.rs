//! The BN dictionary: rows `0..=K` of the visual encoder's BatchNorm gamma/beta, one row per
//! domain (1,700 floats a row for UL-VIO). Row 0 is the source (the model's own values) and is
//! never written; a row is loaded into the model's parameters before a frame of its domain and
//! stored back after its update.

use crate::TtaError;
use autograd_lite::{ParamId, Params};
use vio_model::UlVio;

/// Rows of visual BatchNorm gamma/beta, flat: row `k` is `[conv1 gamma, conv1 beta, conv2
/// gamma, ..., conv6 beta]`, the order of [`UlVio::visual_bn_params`].
#[derive(Clone, Debug, PartialEq)]
pub struct BnDictionary {
    /// The parameters a row holds, with their lengths, in row order.
    params: Vec<(ParamId, usize)>,
    /// `name:len` of each, comma-separated: what a saved dictionary must match.
    layout: String,
    /// FNV-1a of the names and bits of every other parameter and buffer of the model.
    frozen_fingerprint: u64,
    row_len: usize,
    values: Vec<f32>,
}

impl BnDictionary {
    /// A dictionary of the source row alone: `model`'s current visual BatchNorm gamma/beta.
    pub fn new(model: &UlVio) -> Self {
        let p = model.params();
        let params: Vec<(ParamId, usize)> = model
            .visual_bn_params()
            .into_iter()
            .map(|id| (id, p.get(id).value.numel()))
            .collect();
        let layout = params
            .iter()
            .map(|&(id, n)| format!("{}:{n}", p.get(id).name))
            .collect::<Vec<_>>()
            .join(",");
        let row_len = params.iter().map(|&(_, n)| n).sum();
        let mut h = Fnv::default();
        for (id, q) in p.iter() {
            if params.iter().all(|&(r, _)| r != id) {
                h.bytes(q.name.as_bytes());
                for v in q.value.data() {
                    h.bytes(&v.to_bits().to_le_bytes());
                }
            }
        }
        let mut values = Vec::with_capacity(row_len);
        for &(id, _) in &params {
            values.extend_from_slice(p.get(id).value.data());
        }
        BnDictionary {
            params,
            layout,
            frozen_fingerprint: h.0,
            row_len,
            values,
        }
    }

    /// Floats in a row (1,700 for UL-VIO).
    pub fn row_len(&self) -> usize {
        self.row_len
    }

    /// Rows, the source included (`K + 1`).
    pub fn rows(&self) -> usize {
        self.values.len() / self.row_len
    }

    /// Row `k`; panics when `k >= rows()`.
    pub fn row(&self, k: usize) -> &[f32] {
        &self.values[k * self.row_len..(k + 1) * self.row_len]
    }

    /// The parameter names and lengths of a row, `name:len` comma-separated.
    pub fn layout(&self) -> &str {
        &self.layout
    }

    /// A 64-bit FNV-1a hash of the names and values of every parameter and buffer of the model
    /// outside the rows (the frozen weights and running statistics), as they were when the
    /// dictionary was made: rows adapted for other weights do not fit these.
    pub fn frozen_fingerprint(&self) -> u64 {
        self.frozen_fingerprint
    }

    /// Appends a copy of the source row and returns its index.
    pub fn add_source_copy(&mut self) -> usize {
        self.values.extend_from_within(..self.row_len);
        self.rows() - 1
    }

    /// Writes row `k` into `params` (the model's visual BatchNorm gamma/beta).
    pub fn load(&self, k: usize, params: &mut Params) -> Result<(), TtaError> {
        self.check(k)?;
        let mut row = self.row(k);
        for &(id, n) in &self.params {
            let (head, rest) = row.split_at(n);
            params.get_mut(id).value.data_mut().copy_from_slice(head);
            row = rest;
        }
        Ok(())
    }

    /// Copies the visual BatchNorm gamma/beta of `params` into row `k`; row 0, the source, is
    /// never written (an error).
    pub fn store(&mut self, k: usize, params: &Params) -> Result<(), TtaError> {
        self.check(k)?;
        if k == 0 {
            return Err(TtaError::Arg(
                "row 0 is the source and is never written".into(),
            ));
        }
        let row_len = self.row_len;
        let mut row = &mut self.values[k * row_len..(k + 1) * row_len];
        for &(id, n) in &self.params {
            let (head, rest) = row.split_at_mut(n);
            head.copy_from_slice(params.get(id).value.data());
            row = rest;
        }
        Ok(())
    }

    fn check(&self, k: usize) -> Result<(), TtaError> {
        if k >= self.rows() {
            return Err(TtaError::Arg(format!(
                "row {k} of a dictionary of {} rows",
                self.rows()
            )));
        }
        Ok(())
    }

    /// Replaces rows `1..` by `rest` (whole rows, row 0 kept): for reading a saved dictionary.
    pub(crate) fn set_rows_after_source(&mut self, rest: &[f32]) {
        debug_assert_eq!(rest.len() % self.row_len, 0);
        self.values.truncate(self.row_len);
        self.values.extend_from_slice(rest);
    }

    /// Every row, flat.
    pub(crate) fn values(&self) -> &[f32] {
        &self.values
    }
}

/// 64-bit FNV-1a.
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 = (self.0 ^ x as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
}

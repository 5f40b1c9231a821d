//! Row-major GEMM, single-threaded inside: the callers parallelise over tiles. faer's on
//! x86-64; on aarch64 our own (`gemm_neon`), which allocates nothing once warm.

#[cfg(not(target_arch = "aarch64"))]
use faer::linalg::matmul::matmul;
#[cfg(not(target_arch = "aarch64"))]
use faer::{Accum, MatMut, MatRef, Par};

/// A row-major matrix view: `rows x cols`, rows `stride` apart. `t` reads it transposed.
#[derive(Clone, Copy)]
pub struct View<'a> {
    /// The elements, row `i` starting at `i * stride`; at least `(rows - 1) * stride + cols` long.
    pub data: &'a [f32],
    /// Number of rows.
    pub rows: usize,
    /// Number of columns; at most `stride`.
    pub cols: usize,
    /// Distance in elements between the starts of consecutive rows.
    pub stride: usize,
}

impl<'a> View<'a> {
    /// A dense row-major `rows x cols` matrix.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        View {
            data,
            rows,
            cols,
            stride: cols,
        }
    }

    #[cfg(not(target_arch = "aarch64"))]
    fn faer(self) -> MatRef<'a, f32> {
        assert!(
            self.cols <= self.stride && self.data.len() >= span(self.rows, self.cols, self.stride)
        );
        // SAFETY: checked just above that every (i, j) at i * stride + j lies in `data`.
        // (faer 0.24's own `from_row_major_slice_with_stride_mut` lays rows out as columns.)
        unsafe {
            MatRef::from_raw_parts(
                self.data.as_ptr(),
                self.rows,
                self.cols,
                self.stride as isize,
                1,
            )
        }
    }
}

/// Elements a `rows x cols` row-major block with row stride `stride` reaches.
pub(crate) fn span(rows: usize, cols: usize, stride: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * stride + cols
    }
}

/// `dst (m x n, row stride dst_stride) (+)= a (m x k) * b (k x n)`, where `ta`/`tb` say that
/// the stored view is the transpose of the operand.
pub fn gemm(
    dst: &mut [f32],
    dst_stride: usize,
    a: View<'_>,
    ta: bool,
    b: View<'_>,
    tb: bool,
    accumulate: bool,
) {
    let m = if ta { a.cols } else { a.rows };
    let n = if tb { b.rows } else { b.cols };
    assert!(n <= dst_stride && dst.len() >= span(m, n, dst_stride));
    // SAFETY: the block lies inside `dst`, checked above, and `dst` is borrowed exclusively.
    unsafe { gemm_raw(dst.as_mut_ptr(), dst_stride, a, ta, b, tb, accumulate) }
}

/// Like [`gemm`] but into a raw destination shared by tasks that write disjoint blocks.
///
/// # Safety
/// `dst` must be valid for an `a.rows x b.cols` block with row stride `dst_stride`, and no
/// other thread may touch that block meanwhile.
pub(crate) unsafe fn gemm_raw(
    dst: *mut f32,
    dst_stride: usize,
    a: View<'_>,
    ta: bool,
    b: View<'_>,
    tb: bool,
    accumulate: bool,
) {
    #[cfg(target_arch = "aarch64")]
    crate::gemm_neon::gemm(dst, dst_stride, a, ta, b, tb, accumulate);
    #[cfg(not(target_arch = "aarch64"))]
    {
        let a = if ta { a.faer().transpose() } else { a.faer() };
        let b = if tb { b.faer().transpose() } else { b.faer() };
        let d = MatMut::from_raw_parts_mut(dst, a.nrows(), b.ncols(), dst_stride as isize, 1);
        let acc = if accumulate {
            Accum::Add
        } else {
            Accum::Replace
        };
        matmul(d, acc, a, b, 1.0f32, Par::Seq);
    }
}

//! The scalar types the layers run in: f32 for training, f64 for gradient checks.

use std::fmt::Debug;
use std::ops::{AddAssign, DivAssign, MulAssign, SubAssign};

use num_traits::Float;

/// A float the layers can compute in, with its matrix product.
pub trait Real:
    Float + Default + Debug + Send + Sync + AddAssign + SubAssign + MulAssign + DivAssign + 'static
{
    /// Name of the safetensors dtype this type is stored as.
    const DTYPE: &'static str;

    fn of(x: f64) -> Self;

    fn as_f64(self) -> f64;

    /// `C = α·A·B + β·C` on strided matrices (see [`matmul`]).
    ///
    /// # Safety
    /// The pointers and strides must address valid `m×k`, `k×n` and `m×n` matrices.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: Self,
        a: *const Self,
        rsa: isize,
        csa: isize,
        b: *const Self,
        rsb: isize,
        csb: isize,
        beta: Self,
        c: *mut Self,
        rsc: isize,
        csc: isize,
    );
}

/// Implements [`Real`] for a float type with its matrixmultiply kernel.
macro_rules! impl_real {
    ($t:ty, $dtype:literal, $gemm:path) => {
        impl Real for $t {
            const DTYPE: &'static str = $dtype;

            fn of(x: f64) -> Self {
                x as $t
            }

            fn as_f64(self) -> f64 {
                f64::from(self)
            }

            unsafe fn gemm_raw(
                m: usize,
                k: usize,
                n: usize,
                alpha: Self,
                a: *const Self,
                rsa: isize,
                csa: isize,
                b: *const Self,
                rsb: isize,
                csb: isize,
                beta: Self,
                c: *mut Self,
                rsc: isize,
                csc: isize,
            ) {
                // SAFETY: forwarded from the caller's contract.
                unsafe { $gemm(m, k, n, alpha, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
            }
        }
    };
}

impl_real!(f32, "F32", matrixmultiply::sgemm);
impl_real!(f64, "F64", matrixmultiply::dgemm);

/// A read-only strided view of a row-major matrix: `rows × cols` with the given strides.
#[derive(Debug, Clone, Copy)]
pub struct Mat<'a, T> {
    pub data: &'a [T],
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a, T> Mat<'a, T> {
    /// A dense row-major matrix.
    pub fn new(data: &'a [T], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose (no copy).
    pub fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
        }
    }

    /// The first `cols` columns of a matrix whose rows are `row_stride` long.
    pub fn columns(data: &'a [T], rows: usize, cols: usize, row_stride: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            row_stride,
            col_stride: 1,
        }
    }

    fn last_index(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride + 1
        }
    }
}

/// `out[m×n] = a·b` (`accumulate = false`) or `out += a·b`. `out` is dense row-major.
///
/// # Panics
/// If the shapes do not agree or a view reaches past its slice: a programming error,
/// never reachable from input.
pub fn matmul<T: Real>(out: &mut [T], a: Mat<'_, T>, b: Mat<'_, T>, accumulate: bool) {
    matmul_strided(out, b.cols, a, b, accumulate);
}

/// [`matmul`] into rows of `out` that are `out_row_stride` apart (a column block of a
/// wider matrix, say).
///
/// # Panics
/// As [`matmul`].
pub fn matmul_strided<T: Real>(
    out: &mut [T],
    out_row_stride: usize,
    a: Mat<'_, T>,
    b: Mat<'_, T>,
    accumulate: bool,
) {
    assert_eq!(a.cols, b.rows, "matmul: inner dimensions differ");
    assert!(a.last_index() <= a.data.len(), "matmul: a out of bounds");
    assert!(b.last_index() <= b.data.len(), "matmul: b out of bounds");
    if a.rows == 0 || b.cols == 0 {
        return;
    }
    assert!(b.cols <= out_row_stride, "matmul: output rows overlap");
    assert!(
        out.len() >= (a.rows - 1) * out_row_stride + b.cols,
        "matmul: out too small"
    );
    let beta = if accumulate { T::one() } else { T::zero() };
    // SAFETY: bounds checked above; matrixmultiply does not read C when beta = 0.
    unsafe {
        T::gemm_raw(
            a.rows,
            a.cols,
            b.cols,
            T::one(),
            a.data.as_ptr(),
            a.row_stride as isize,
            a.col_stride as isize,
            b.data.as_ptr(),
            b.row_stride as isize,
            b.col_stride as isize,
            beta,
            out.as_mut_ptr(),
            out_row_stride as isize,
            1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_with_transposes_and_column_views() {
        // a = [[1,2,3],[4,5,6]], b = [[1,0],[0,1],[1,1]] → a·b = [[4,5],[10,11]].
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        let mut c = [0.0f64; 4];
        matmul(&mut c, Mat::new(&a, 2, 3), Mat::new(&b, 3, 2), false);
        assert_eq!(c, [4.0, 5.0, 10.0, 11.0]);
        // aᵀ·a = [[17,22,27],[22,29,36],[27,36,45]] (first row checked).
        let mut d = [0.0f64; 9];
        matmul(&mut d, Mat::new(&a, 2, 3).t(), Mat::new(&a, 2, 3), false);
        assert_eq!(&d[..3], &[17.0, 22.0, 27.0]);
        // Columns 0..2 of a (row stride 3) times the identity, accumulated twice.
        let id = [1.0, 0.0, 0.0, 1.0];
        let mut e = [0.0f64; 4];
        matmul(
            &mut e,
            Mat::columns(&a, 2, 2, 3),
            Mat::new(&id, 2, 2),
            false,
        );
        matmul(&mut e, Mat::columns(&a, 2, 2, 3), Mat::new(&id, 2, 2), true);
        assert_eq!(e, [2.0, 4.0, 8.0, 10.0]);
    }
}

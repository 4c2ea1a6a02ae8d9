//! `y = x Wᵀ + b` with `W` stored `[out, in]` as PyTorch stores it.

use rand::Rng;

use crate::param::{Module, Param};
use crate::real::{Mat, Real, matmul};

#[derive(Debug, Clone, PartialEq)]
pub struct Linear<T> {
    pub weight: Param<T>,
    pub bias: Param<T>,
    pub in_dim: usize,
    pub out_dim: usize,
}

impl<T: Real> Linear<T> {
    /// PyTorch's default initialisation: both tensors `U(±1/√in)`.
    pub fn new<R: Rng>(prefix: &str, in_dim: usize, out_dim: usize, rng: &mut R) -> Self {
        let bound = 1.0 / (in_dim as f64).sqrt();
        Self {
            weight: Param::uniform(format!("{prefix}.weight"), &[out_dim, in_dim], bound, rng),
            bias: Param::uniform(format!("{prefix}.bias"), &[out_dim], bound, rng),
            in_dim,
            out_dim,
        }
    }

    /// `y[n, out] = x[n, in] Wᵀ + b`.
    pub fn forward(&self, x: &[T], n: usize, y: &mut [T]) {
        self.forward_cols(x, n, self.in_dim, y);
    }

    /// The product with the first `cols` input columns of W only (`x` is `[n, cols]`), plus
    /// the bias: the rest of the input is added by the caller (a gathered one-hot, say).
    pub fn forward_cols(&self, x: &[T], n: usize, cols: usize, y: &mut [T]) {
        let out = self.out_dim;
        for row in y[..n * out].chunks_exact_mut(out) {
            row.copy_from_slice(&self.bias.value);
        }
        let w = Mat::columns(&self.weight.value, out, cols, self.in_dim).t();
        matmul(y, Mat::new(x, n, cols), w, true);
    }

    /// Accumulates `dW += dyᵀ x`, `db += Σ dy`, and writes `dx = dy W` if asked.
    pub fn backward(&mut self, x: &[T], dy: &[T], n: usize, dx: Option<&mut [T]>) {
        self.backward_cols(x, dy, n, self.in_dim, dx);
    }

    /// [`Self::backward`] for the first `cols` input columns (see [`Self::forward_cols`]).
    pub fn backward_cols(
        &mut self,
        x: &[T],
        dy: &[T],
        n: usize,
        cols: usize,
        dx: Option<&mut [T]>,
    ) {
        let out = self.out_dim;
        let stride = self.in_dim;
        for row in dy[..n * out].chunks_exact(out) {
            for (b, &d) in self.bias.grad.iter_mut().zip(row) {
                *b += d;
            }
        }
        if cols == stride {
            matmul(
                &mut self.weight.grad,
                Mat::new(dy, n, out).t(),
                Mat::new(x, n, cols),
                true,
            );
        } else {
            let mut g = vec![T::zero(); out * cols];
            matmul(
                &mut g,
                Mat::new(dy, n, out).t(),
                Mat::new(x, n, cols),
                false,
            );
            for (o, row) in g.chunks_exact(cols).enumerate() {
                for (w, &v) in self.weight.grad[o * stride..o * stride + cols]
                    .iter_mut()
                    .zip(row)
                {
                    *w += v;
                }
            }
        }
        if let Some(dx) = dx {
            let w = Mat::columns(&self.weight.value, out, cols, stride);
            matmul(dx, Mat::new(dy, n, out), w, false);
        }
    }
}

impl<T: Real> Module<T> for Linear<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        f(&self.weight);
        f(&self.bias);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        f(&mut self.weight);
        f(&mut self.bias);
    }
}

/// `max(x, 0)` in place.
pub fn relu<T: Real>(x: &mut [T]) {
    for v in x {
        if *v < T::zero() {
            *v = T::zero();
        }
    }
}

/// `dx = dy · [y > 0]` in place on `dy`, from the ReLU's output `y`.
pub fn relu_backward<T: Real>(y: &[T], dy: &mut [T]) {
    for (d, &v) in dy.iter_mut().zip(y) {
        if v <= T::zero() {
            *d = T::zero();
        }
    }
}

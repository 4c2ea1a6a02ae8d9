//! The GRU cell, with PyTorch's (and Cho et al.'s) equations, gates in the order r, z, n:
//!
//! ```text
//! r  = σ(W_ir x + b_ir + W_hr h + b_hr)
//! z  = σ(W_iz x + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
//! h' = (1 − z) ⊙ n + z ⊙ h
//! ```
//!
//! [`GruCell::step`] keeps what the backward pass needs in a [`GruCache`];
//! [`GruCell::backward_step`] returns the input gradients and leaves the gate gradients in
//! the cache so that the weight gradients of a whole sequence are one product each
//! ([`GruCell::accumulate_weight_grads`]).

use rand::Rng;

use crate::param::{Module, Param};
use crate::real::{Mat, Real, matmul};

#[derive(Debug, Clone, PartialEq)]
pub struct GruCell<T> {
    pub w_ih: Param<T>,
    pub w_hh: Param<T>,
    pub b_ih: Param<T>,
    pub b_hh: Param<T>,
    pub in_dim: usize,
    pub hidden: usize,
}

/// The gates of one step for a batch, and after the backward pass their gradients.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GruCache<T> {
    pub r: Vec<T>,
    pub z: Vec<T>,
    pub n: Vec<T>,
    /// `W_hn h + b_hn`.
    pub hn: Vec<T>,
    /// Gradients of the input-side and hidden-side pre-activations `[B, 3H]`.
    pub d_gi: Vec<T>,
    pub d_gh: Vec<T>,
}

fn sigmoid<T: Real>(x: T) -> T {
    T::one() / (T::one() + (-x).exp())
}

impl<T: Real> GruCell<T> {
    /// PyTorch's initialisation: every tensor `U(±1/√H)`.
    pub fn new<R: Rng>(prefix: &str, in_dim: usize, hidden: usize, rng: &mut R) -> Self {
        let b = 1.0 / (hidden as f64).sqrt();
        Self {
            w_ih: Param::uniform(format!("{prefix}.weight_ih"), &[3 * hidden, in_dim], b, rng),
            w_hh: Param::uniform(format!("{prefix}.weight_hh"), &[3 * hidden, hidden], b, rng),
            b_ih: Param::uniform(format!("{prefix}.bias_ih"), &[3 * hidden], b, rng),
            b_hh: Param::uniform(format!("{prefix}.bias_hh"), &[3 * hidden], b, rng),
            in_dim,
            hidden,
        }
    }

    /// One step for a batch: `h_new[B, H]` from `x[B, In]` and `h[B, H]`.
    pub fn step(&self, x: &[T], h: &[T], batch: usize, cache: &mut GruCache<T>, h_new: &mut [T]) {
        let hd = self.hidden;
        let g3 = 3 * hd;
        let mut gi = vec![T::zero(); batch * g3];
        let mut gh = vec![T::zero(); batch * g3];
        for row in gi.chunks_exact_mut(g3) {
            row.copy_from_slice(&self.b_ih.value);
        }
        for row in gh.chunks_exact_mut(g3) {
            row.copy_from_slice(&self.b_hh.value);
        }
        matmul(
            &mut gi,
            Mat::new(x, batch, self.in_dim),
            Mat::new(&self.w_ih.value, g3, self.in_dim).t(),
            true,
        );
        matmul(
            &mut gh,
            Mat::new(h, batch, hd),
            Mat::new(&self.w_hh.value, g3, hd).t(),
            true,
        );
        cache.r.resize(batch * hd, T::zero());
        cache.z.resize(batch * hd, T::zero());
        cache.n.resize(batch * hd, T::zero());
        cache.hn.resize(batch * hd, T::zero());
        for b in 0..batch {
            let (gi, gh) = (&gi[b * g3..(b + 1) * g3], &gh[b * g3..(b + 1) * g3]);
            for j in 0..hd {
                let i = b * hd + j;
                let r = sigmoid(gi[j] + gh[j]);
                let z = sigmoid(gi[hd + j] + gh[hd + j]);
                let hn = gh[2 * hd + j];
                let n = (gi[2 * hd + j] + r * hn).tanh();
                cache.r[i] = r;
                cache.z[i] = z;
                cache.n[i] = n;
                cache.hn[i] = hn;
                h_new[i] = (T::one() - z) * n + z * h[i];
            }
        }
    }

    /// Backward through one step: from `dh_new` computes the gate gradients (kept in
    /// `cache`), writes `dh` (the gradient on the previous hidden state) and, if asked,
    /// `dx`. Weight gradients are not touched: see [`Self::accumulate_weight_grads`].
    pub fn backward_step(
        &self,
        h: &[T],
        dh_new: &[T],
        batch: usize,
        cache: &mut GruCache<T>,
        dh: &mut [T],
        dx: Option<&mut [T]>,
    ) {
        let hd = self.hidden;
        let g3 = 3 * hd;
        cache.d_gi.resize(batch * g3, T::zero());
        cache.d_gh.resize(batch * g3, T::zero());
        for b in 0..batch {
            for j in 0..hd {
                let i = b * hd + j;
                let (r, z, n, hn) = (cache.r[i], cache.z[i], cache.n[i], cache.hn[i]);
                let d = dh_new[i];
                let dn = d * (T::one() - z) * (T::one() - n * n);
                let dz = d * (h[i] - n) * z * (T::one() - z);
                let dr = dn * hn * r * (T::one() - r);
                dh[i] = d * z;
                let o = b * g3;
                cache.d_gi[o + j] = dr;
                cache.d_gi[o + hd + j] = dz;
                cache.d_gi[o + 2 * hd + j] = dn;
                cache.d_gh[o + j] = dr;
                cache.d_gh[o + hd + j] = dz;
                cache.d_gh[o + 2 * hd + j] = dn * r;
            }
        }
        matmul(
            dh,
            Mat::new(&cache.d_gh, batch, g3),
            Mat::new(&self.w_hh.value, g3, hd),
            true,
        );
        if let Some(dx) = dx {
            matmul(
                dx,
                Mat::new(&cache.d_gi, batch, g3),
                Mat::new(&self.w_ih.value, g3, self.in_dim),
                false,
            );
        }
    }

    /// `dW_ih += d_giᵀ x`, `dW_hh += d_ghᵀ h`, and the bias sums, for `rows` stacked rows
    /// (a whole sequence at once).
    pub fn accumulate_weight_grads(
        &mut self,
        x: &[T],
        h: &[T],
        d_gi: &[T],
        d_gh: &[T],
        rows: usize,
    ) {
        let g3 = 3 * self.hidden;
        matmul(
            &mut self.w_ih.grad,
            Mat::new(d_gi, rows, g3).t(),
            Mat::new(x, rows, self.in_dim),
            true,
        );
        matmul(
            &mut self.w_hh.grad,
            Mat::new(d_gh, rows, g3).t(),
            Mat::new(h, rows, self.hidden),
            true,
        );
        for (row_i, row_h) in d_gi[..rows * g3]
            .chunks_exact(g3)
            .zip(d_gh.chunks_exact(g3))
        {
            for k in 0..g3 {
                self.b_ih.grad[k] += row_i[k];
                self.b_hh.grad[k] += row_h[k];
            }
        }
    }
}

impl<T: Real> Module<T> for GruCell<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        f(&self.w_ih);
        f(&self.w_hh);
        f(&self.b_ih);
        f(&self.b_hh);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        f(&mut self.w_ih);
        f(&mut self.w_hh);
        f(&mut self.b_ih);
        f(&mut self.b_hh);
    }
}

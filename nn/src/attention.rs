//! Multi-head self-attention over the tokens of all agents under a band mask.
//!
//! Tokens are laid out `[B, T, K, D]` (episode, slot, agent, feature). A token at slot `t`
//! attends to every agent's tokens at slots `t−T_H+1 ..= t` of its own episode: the
//! dependency structure of eq. attention's history windows, with every token projected
//! once instead of once per window it falls in. Slots before 0 are absent (masked), not
//! zero tokens.

use rand::Rng;

use crate::linear::Linear;
use crate::param::{Module, Param};
use crate::real::{Mat, Real, matmul_strided};

/// The shape of a token batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TokenShape {
    pub batch: usize,
    pub slots: usize,
    pub agents: usize,
}

impl TokenShape {
    pub fn tokens(&self) -> usize {
        self.batch * self.slots * self.agents
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BandAttention<T> {
    pub q: Linear<T>,
    pub k: Linear<T>,
    pub v: Linear<T>,
    pub out: Linear<T>,
    pub heads: usize,
    pub dim: usize,
    pub band: usize,
}

/// What the backward pass needs from the forward pass.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AttentionCache<T> {
    pub q: Vec<T>,
    pub k: Vec<T>,
    pub v: Vec<T>,
    /// Heads' outputs, concatenated `[N, D]` (the output projection's input).
    pub o: Vec<T>,
    /// Attention weights `[B, U, L, (2·T_H − 1)·K]` with `L = T·K`: each query's row holds its
    /// chunk's keys (zero outside the band).
    pub p: Vec<T>,
}

impl<T: Real> BandAttention<T> {
    pub fn new<R: Rng>(prefix: &str, dim: usize, heads: usize, band: usize, rng: &mut R) -> Self {
        Self {
            q: Linear::new(&format!("{prefix}.q"), dim, dim, rng),
            k: Linear::new(&format!("{prefix}.k"), dim, dim, rng),
            v: Linear::new(&format!("{prefix}.v"), dim, dim, rng),
            out: Linear::new(&format!("{prefix}.out"), dim, dim, rng),
            heads,
            dim,
            band,
        }
    }

    fn head_dim(&self) -> usize {
        self.dim / self.heads
    }

    /// First slot of slot t's window.
    fn window_start(&self, t: usize) -> usize {
        (t + 1).saturating_sub(self.band)
    }

    /// Slot chunks of the queries: `(t0, t1, k0)` — queries of slots `t0..t1` see keys of
    /// slots `k0..t1`.
    fn chunks(&self, slots: usize) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..slots)
            .step_by(self.band)
            .map(move |t0| (t0, (t0 + self.band).min(slots), self.window_start(t0)))
    }

    /// Width of a stored row of attention weights: the keys of one chunk.
    fn key_span(&self, agents: usize) -> usize {
        (2 * self.band - 1) * agents
    }

    /// `y[N, D]` for tokens `x[N, D]`.
    ///
    /// Queries are taken `T_H` slots at a time; a chunk's scores against the keys its band
    /// can reach are one matrix product, and the band is applied in the softmax (weights
    /// outside it are exactly 0). Every weight is computed once per query and key pair
    /// that can interact, give or take a chunk's triangle.
    pub fn forward(&self, x: &[T], shape: TokenShape, cache: &mut AttentionCache<T>, y: &mut [T]) {
        let n = shape.tokens();
        let (d, dh, a) = (self.dim, self.head_dim(), shape.agents);
        let l = shape.slots * a;
        let span = self.key_span(a);
        cache.q.resize(n * d, T::zero());
        cache.k.resize(n * d, T::zero());
        cache.v.resize(n * d, T::zero());
        cache.o.resize(n * d, T::zero());
        cache
            .p
            .resize(shape.batch * self.heads * l * span, T::zero());
        self.q.forward(x, n, &mut cache.q);
        self.k.forward(x, n, &mut cache.k);
        self.v.forward(x, n, &mut cache.v);
        let scale = T::of(1.0 / (dh as f64).sqrt());
        for b in 0..shape.batch {
            for u in 0..self.heads {
                let off = b * l * d + u * dh;
                let p_head = &mut cache.p[(b * self.heads + u) * l * span..][..l * span];
                for (t0, t1, k0) in self.chunks(shape.slots) {
                    let (rq, rk) = ((t1 - t0) * a, (t1 - k0) * a);
                    let p = &mut p_head[t0 * a * span..];
                    let q = Mat::columns(&cache.q[off + t0 * a * d..], rq, dh, d);
                    let k = Mat::columns(&cache.k[off + k0 * a * d..], rk, dh, d);
                    matmul_strided(p, span, q, k.t(), false);
                    for (i, row) in p.chunks_mut(span).take(rq).enumerate() {
                        let (lo, hi) = self.window(t0 + i / a, a);
                        let (lo, hi) = (lo - k0 * a, hi - k0 * a);
                        let mut max = T::neg_infinity();
                        for s in &mut row[lo..hi] {
                            *s *= scale;
                            max = max.max(*s);
                        }
                        let mut sum = T::zero();
                        for s in &mut row[lo..hi] {
                            *s = (*s - max).exp();
                            sum += *s;
                        }
                        let inv = T::one() / sum;
                        row[..lo].iter_mut().for_each(|s| *s = T::zero());
                        row[lo..hi].iter_mut().for_each(|s| *s *= inv);
                        row[hi..].iter_mut().for_each(|s| *s = T::zero());
                    }
                    let v = Mat::columns(&cache.v[off + k0 * a * d..], rk, dh, d);
                    let pm = Mat::columns(p, rq, rk, span);
                    matmul_strided(&mut cache.o[off + t0 * a * d..], d, pm, v, false);
                }
            }
        }
        self.out.forward(&cache.o, n, y);
    }

    /// Key columns `[lo, hi)` a query at slot `t` may attend to, in token order.
    fn window(&self, t: usize, agents: usize) -> (usize, usize) {
        (self.window_start(t) * agents, (t + 1) * agents)
    }

    /// Accumulates every parameter gradient and writes `dx[N, D]` from `dy[N, D]`.
    pub fn backward(
        &mut self,
        x: &[T],
        shape: TokenShape,
        cache: &AttentionCache<T>,
        dy: &[T],
        dx: &mut [T],
    ) {
        let n = shape.tokens();
        let (d, dh, a) = (self.dim, self.head_dim(), shape.agents);
        let l = shape.slots * a;
        let span = self.key_span(a);
        let mut d_o = vec![T::zero(); n * d];
        self.out.backward(&cache.o, dy, n, Some(&mut d_o));
        let mut dq = vec![T::zero(); n * d];
        let mut dk = vec![T::zero(); n * d];
        let mut dv = vec![T::zero(); n * d];
        let scale = T::of(1.0 / (dh as f64).sqrt());
        let mut ds = vec![T::zero(); self.band * a * span];
        for b in 0..shape.batch {
            for u in 0..self.heads {
                let off = b * l * d + u * dh;
                let p_head = &cache.p[(b * self.heads + u) * l * span..][..l * span];
                for (t0, t1, k0) in self.chunks(shape.slots) {
                    let (rq, rk) = ((t1 - t0) * a, (t1 - k0) * a);
                    let p = &p_head[t0 * a * span..];
                    let go = Mat::columns(&d_o[off + t0 * a * d..], rq, dh, d);
                    let v = Mat::columns(&cache.v[off + k0 * a * d..], rk, dh, d);
                    // dP = dO·Vᵀ, then the softmax's backward within the band, times the scale.
                    matmul_strided(&mut ds, span, go, v.t(), false);
                    for (i, (row, prow)) in
                        ds.chunks_mut(span).zip(p.chunks(span)).take(rq).enumerate()
                    {
                        let (lo, hi) = self.window(t0 + i / a, a);
                        let (lo, hi) = (lo - k0 * a, hi - k0 * a);
                        let pdp = row[lo..hi]
                            .iter()
                            .zip(&prow[lo..hi])
                            .fold(T::zero(), |s, (&g, &p)| s + g * p);
                        row[..lo].iter_mut().for_each(|s| *s = T::zero());
                        for (g, &p) in row[lo..hi].iter_mut().zip(&prow[lo..hi]) {
                            *g = p * (*g - pdp) * scale;
                        }
                        row[hi..rk].iter_mut().for_each(|s| *s = T::zero());
                    }
                    let q = Mat::columns(&cache.q[off + t0 * a * d..], rq, dh, d);
                    let k = Mat::columns(&cache.k[off + k0 * a * d..], rk, dh, d);
                    let ds_m = Mat::columns(&ds, rq, rk, span);
                    let pm = Mat::columns(p, rq, rk, span);
                    matmul_strided(&mut dq[off + t0 * a * d..], d, ds_m, k, false);
                    // Keys serve several chunks: their gradients accumulate.
                    matmul_strided(&mut dk[off + k0 * a * d..], d, ds_m.t(), q, true);
                    matmul_strided(&mut dv[off + k0 * a * d..], d, pm.t(), go, true);
                }
            }
        }
        let mut tmp = vec![T::zero(); n * d];
        self.q.backward(x, &dq, n, Some(dx));
        self.k.backward(x, &dk, n, Some(&mut tmp));
        add_into(dx, &tmp);
        self.v.backward(x, &dv, n, Some(&mut tmp));
        add_into(dx, &tmp);
    }
}

/// `a += b` elementwise.
pub fn add_into<T: Real>(a: &mut [T], b: &[T]) {
    for (x, &y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

impl<T: Real> Module<T> for BandAttention<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        self.q.visit(f);
        self.k.visit(f);
        self.v.visit(f);
        self.out.visit(f);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        self.q.visit_mut(f);
        self.k.visit_mut(f);
        self.v.visit_mut(f);
        self.out.visit_mut(f);
    }
}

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
use crate::real::Real;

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
    /// Attention weights `[N, U, K·T_H]` (only the first `L` of each row are used).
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

    /// `y[N, D]` for tokens `x[N, D]`.
    pub fn forward(&self, x: &[T], shape: TokenShape, cache: &mut AttentionCache<T>, y: &mut [T]) {
        let n = shape.tokens();
        let (d, dh, u_count) = (self.dim, self.head_dim(), self.heads);
        let lmax = shape.agents * self.band;
        cache.q.resize(n * d, T::zero());
        cache.k.resize(n * d, T::zero());
        cache.v.resize(n * d, T::zero());
        cache.o.resize(n * d, T::zero());
        cache.p.resize(n * u_count * lmax, T::zero());
        self.q.forward(x, n, &mut cache.q);
        self.k.forward(x, n, &mut cache.k);
        self.v.forward(x, n, &mut cache.v);
        let scale = T::of(1.0 / (dh as f64).sqrt());
        let mut scores = vec![T::zero(); lmax];
        for b in 0..shape.batch {
            for t in 0..shape.slots {
                let s0 = self.window_start(t);
                let base = (b * shape.slots + s0) * shape.agents;
                let l = (t - s0 + 1) * shape.agents;
                for a in 0..shape.agents {
                    let qi = (b * shape.slots + t) * shape.agents + a;
                    for u in 0..u_count {
                        let off = u * dh;
                        let q = &cache.q[qi * d + off..qi * d + off + dh];
                        let mut max = T::neg_infinity();
                        for (j, s) in scores[..l].iter_mut().enumerate() {
                            let kr = &cache.k[(base + j) * d + off..(base + j) * d + off + dh];
                            *s = dot(q, kr) * scale;
                            max = max.max(*s);
                        }
                        let mut sum = T::zero();
                        for s in &mut scores[..l] {
                            *s = (*s - max).exp();
                            sum += *s;
                        }
                        let p = &mut cache.p[(qi * u_count + u) * lmax..][..l];
                        let o = &mut cache.o[qi * d + off..qi * d + off + dh];
                        o.iter_mut().for_each(|x| *x = T::zero());
                        for (j, (pj, &s)) in p.iter_mut().zip(&scores[..l]).enumerate() {
                            *pj = s / sum;
                            let vr = &cache.v[(base + j) * d + off..(base + j) * d + off + dh];
                            for (oo, &vv) in o.iter_mut().zip(vr) {
                                *oo += *pj * vv;
                            }
                        }
                    }
                }
            }
        }
        self.out.forward(&cache.o, n, y);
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
        let (d, dh, u_count) = (self.dim, self.head_dim(), self.heads);
        let lmax = shape.agents * self.band;
        let mut d_o = vec![T::zero(); n * d];
        self.out.backward(&cache.o, dy, n, Some(&mut d_o));
        let mut dq = vec![T::zero(); n * d];
        let mut dk = vec![T::zero(); n * d];
        let mut dv = vec![T::zero(); n * d];
        let scale = T::of(1.0 / (dh as f64).sqrt());
        let mut dp = vec![T::zero(); lmax];
        for b in 0..shape.batch {
            for t in 0..shape.slots {
                let s0 = self.window_start(t);
                let base = (b * shape.slots + s0) * shape.agents;
                let l = (t - s0 + 1) * shape.agents;
                for a in 0..shape.agents {
                    let qi = (b * shape.slots + t) * shape.agents + a;
                    for u in 0..u_count {
                        let off = u * dh;
                        let p = &cache.p[(qi * u_count + u) * lmax..][..l];
                        let go = &d_o[qi * d + off..qi * d + off + dh];
                        let mut pdp = T::zero();
                        for (j, dpj) in dp[..l].iter_mut().enumerate() {
                            let row = (base + j) * d + off;
                            *dpj = dot(go, &cache.v[row..row + dh]);
                            pdp += p[j] * *dpj;
                            for (g, &o) in dv[row..row + dh].iter_mut().zip(go) {
                                *g += p[j] * o;
                            }
                        }
                        let q = &cache.q[qi * d + off..qi * d + off + dh];
                        for j in 0..l {
                            let ds = p[j] * (dp[j] - pdp) * scale;
                            let row = (base + j) * d + off;
                            for c in 0..dh {
                                dq[qi * d + off + c] += ds * cache.k[row + c];
                                dk[row + c] += ds * q[c];
                            }
                        }
                    }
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

fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    a.iter().zip(b).fold(T::zero(), |s, (&x, &y)| s + x * y)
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

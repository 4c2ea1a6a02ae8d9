//! The attention-based coordinator (eq. attention): one pre-norm transformer encoder layer
//! over the χ tokens of all agents in the last `T_H` slots, then an MLP that reads Ω_t out
//! of the slot's tokens.
//!
//! Every token of an episode is embedded once — `W_in χ_{k,t} + e_agent[k] + e_slot[t]` —
//! and attends under a band mask to every agent's tokens of slots `t−T_H+1 ..= t`
//! ([`BandAttention`]), so each slot's output depends on exactly the window eq. attention
//! gives it. Ω_t is `read2(ReLU(read1(concat_k x_{k,t})))`, the concatenation of the K
//! encoded tokens of slot t in agent order.

use armarl_nn::attention::{AttentionCache, BandAttention, TokenShape, add_into};
use armarl_nn::layer_norm::{LayerNorm, LayerNormCache};
use armarl_nn::linear::{Linear, relu, relu_backward};
use armarl_nn::{Module, Param, Real};
use rand::Rng;

/// The coordinator's shape: what [`Coordinator::new`] is built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoordinatorConfig {
    /// K: the agents, one token each per slot.
    pub agents: usize,
    /// T: the slots of an episode.
    pub slots: usize,
    /// H: the size of each agent's embedding χ.
    pub chi_dim: usize,
    /// D: the model dimension.
    pub dim: usize,
    pub heads: usize,
    /// The attention's band (slots each token sees back and ahead).
    pub band: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Coordinator<T> {
    pub agents: usize,
    pub slots: usize,
    pub chi_dim: usize,
    pub dim: usize,
    pub input: Linear<T>,
    pub agent_embedding: Param<T>,
    pub slot_embedding: Param<T>,
    pub ln1: LayerNorm<T>,
    pub attention: BandAttention<T>,
    pub ln2: LayerNorm<T>,
    pub ffn1: Linear<T>,
    pub ffn2: Linear<T>,
    pub readout1: Linear<T>,
    pub readout2: Linear<T>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoordinatorCache<T> {
    batch: usize,
    x0: Vec<T>,
    ln1: LayerNormCache<T>,
    a: Vec<T>,
    att: AttentionCache<T>,
    x1: Vec<T>,
    ln2: LayerNormCache<T>,
    l2: Vec<T>,
    f1: Vec<T>,
    x2: Vec<T>,
    r1: Vec<T>,
}

/// Sets `v` to `n` zeros, reusing its allocation.
fn zeroed<T: Real>(v: &mut Vec<T>, n: usize) {
    v.clear();
    v.resize(n, T::zero());
}

/// Width of the feed-forward block relative to the model dimension.
pub const FFN_MULT: usize = 2;

impl<T: Real> Coordinator<T> {
    /// Fresh parameters named `prefix.*`, drawn from `rng`.
    pub fn new<R: Rng>(prefix: &str, config: &CoordinatorConfig, rng: &mut R) -> Self {
        let CoordinatorConfig {
            agents,
            slots,
            chi_dim,
            dim,
            heads,
            band,
        } = *config;
        let emb = 1.0 / (dim as f64).sqrt();
        Self {
            agents,
            slots,
            chi_dim,
            dim,
            input: Linear::new(&format!("{prefix}.input"), chi_dim, dim, rng),
            agent_embedding: Param::uniform(
                format!("{prefix}.agent_embedding"),
                &[agents, dim],
                emb,
                rng,
            ),
            slot_embedding: Param::uniform(
                format!("{prefix}.slot_embedding"),
                &[slots, dim],
                emb,
                rng,
            ),
            ln1: LayerNorm::new(&format!("{prefix}.ln1"), dim),
            attention: BandAttention::new(&format!("{prefix}.attention"), dim, heads, band, rng),
            ln2: LayerNorm::new(&format!("{prefix}.ln2"), dim),
            ffn1: Linear::new(&format!("{prefix}.ffn1"), dim, FFN_MULT * dim, rng),
            ffn2: Linear::new(&format!("{prefix}.ffn2"), FFN_MULT * dim, dim, rng),
            readout1: Linear::new(&format!("{prefix}.readout1"), agents * dim, dim, rng),
            readout2: Linear::new(&format!("{prefix}.readout2"), dim, dim, rng),
        }
    }

    fn shape(&self, batch: usize) -> TokenShape {
        TokenShape {
            batch,
            slots: self.slots,
            agents: self.agents,
        }
    }

    /// Ω `[B·T, D]` from the tokens χ `[B, T, K, H]`.
    pub fn forward(&self, chi: &[T], batch: usize, c: &mut CoordinatorCache<T>) -> Vec<T> {
        let (d, k, t) = (self.dim, self.agents, self.slots);
        let n = batch * t * k;
        c.batch = batch;
        zeroed(&mut c.x0, n * d);
        self.input.forward(chi, n, &mut c.x0);
        for (i, row) in c.x0.chunks_exact_mut(d).enumerate() {
            let (a, s) = (i % k, (i / k) % t);
            for j in 0..d {
                row[j] +=
                    self.agent_embedding.value[a * d + j] + self.slot_embedding.value[s * d + j];
            }
        }
        zeroed(&mut c.a, n * d);
        self.ln1.forward(&c.x0, n, &mut c.ln1, &mut c.a);
        let mut att = vec![T::zero(); n * d];
        self.attention
            .forward(&c.a, self.shape(batch), &mut c.att, &mut att);
        c.x1.clear();
        c.x1.extend_from_slice(&c.x0);
        add_into(&mut c.x1, &att);
        zeroed(&mut c.l2, n * d);
        self.ln2.forward(&c.x1, n, &mut c.ln2, &mut c.l2);
        zeroed(&mut c.f1, n * FFN_MULT * d);
        self.ffn1.forward(&c.l2, n, &mut c.f1);
        relu(&mut c.f1);
        c.x2.clear();
        c.x2.extend_from_slice(&c.x1);
        let mut f2 = vec![T::zero(); n * d];
        self.ffn2.forward(&c.f1, n, &mut f2);
        add_into(&mut c.x2, &f2);
        let rows = batch * t;
        zeroed(&mut c.r1, rows * d);
        self.readout1.forward(&c.x2, rows, &mut c.r1);
        relu(&mut c.r1);
        let mut omega = vec![T::zero(); rows * d];
        self.readout2.forward(&c.r1, rows, &mut omega);
        omega
    }

    /// Accumulates every parameter gradient; returns `∂L/∂χ` `[B, T, K, H]`.
    pub fn backward(&mut self, chi: &[T], c: &CoordinatorCache<T>, d_omega: &[T]) -> Vec<T> {
        let (d, k, t, batch) = (self.dim, self.agents, self.slots, c.batch);
        let (n, rows) = (batch * t * k, batch * t);
        let mut d_r1 = vec![T::zero(); rows * d];
        self.readout2
            .backward(&c.r1, d_omega, rows, Some(&mut d_r1));
        relu_backward(&c.r1, &mut d_r1);
        let mut d_x2 = vec![T::zero(); n * d];
        self.readout1.backward(&c.x2, &d_r1, rows, Some(&mut d_x2));
        // x2 = x1 + ffn2(ReLU(ffn1(ln2(x1)))).
        let mut d_f1 = vec![T::zero(); n * FFN_MULT * d];
        self.ffn2.backward(&c.f1, &d_x2, n, Some(&mut d_f1));
        relu_backward(&c.f1, &mut d_f1);
        let mut d_l2 = vec![T::zero(); n * d];
        self.ffn1.backward(&c.l2, &d_f1, n, Some(&mut d_l2));
        let mut d_x1 = vec![T::zero(); n * d];
        self.ln2.backward(&c.ln2, &d_l2, n, &mut d_x1);
        add_into(&mut d_x1, &d_x2);
        // x1 = x0 + attention(ln1(x0)).
        let mut d_a = vec![T::zero(); n * d];
        let shape = self.shape(batch);
        self.attention
            .backward(&c.a, shape, &c.att, &d_x1, &mut d_a);
        let mut d_x0 = vec![T::zero(); n * d];
        self.ln1.backward(&c.ln1, &d_a, n, &mut d_x0);
        add_into(&mut d_x0, &d_x1);
        for (i, row) in d_x0.chunks_exact(d).enumerate() {
            let (a, s) = (i % k, (i / k) % t);
            for j in 0..d {
                self.agent_embedding.grad[a * d + j] += row[j];
                self.slot_embedding.grad[s * d + j] += row[j];
            }
        }
        let mut d_chi = vec![T::zero(); n * self.chi_dim];
        self.input.backward(chi, &d_x0, n, Some(&mut d_chi));
        d_chi
    }
}

impl<T: Real> Module<T> for Coordinator<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        self.input.visit(f);
        f(&self.agent_embedding);
        f(&self.slot_embedding);
        self.ln1.visit(f);
        self.attention.visit(f);
        self.ln2.visit(f);
        self.ffn1.visit(f);
        self.ffn2.visit(f);
        self.readout1.visit(f);
        self.readout2.visit(f);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        self.input.visit_mut(f);
        f(&mut self.agent_embedding);
        f(&mut self.slot_embedding);
        self.ln1.visit_mut(f);
        self.attention.visit_mut(f);
        self.ln2.visit_mut(f);
        self.ffn1.visit_mut(f);
        self.ffn2.visit_mut(f);
        self.readout1.visit_mut(f);
        self.readout2.visit_mut(f);
    }
}

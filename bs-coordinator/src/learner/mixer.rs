//! The QMIX-style hypernetwork mixer Υ_Θ (eq. globalQ): the conditioning state `s`
//! generates non-negative first- and second-layer weights, a first-layer bias and a
//! state-value bias, so that `Q_G` is monotone in every `Q_k`:
//!
//! ```text
//! w1 = |W_w1 s + b_w1| [K, E]      b1 = W_b1 s + b_b1 [E]
//! h  = ELU(Σ_k Q_k w1[k] + b1)     w2 = |W_w2 s + b_w2| [E]
//! V  = v2(ReLU(v1(s)))             Q_G = h · w2 + V
//! ```

use armarl_nn::linear::{Linear, relu, relu_backward};
use armarl_nn::{Module, Param, Real};
use rand::Rng;

#[derive(Debug, Clone, PartialEq)]
pub struct Mixer<T> {
    pub agents: usize,
    pub state_dim: usize,
    pub embed: usize,
    pub hyper_w1: Linear<T>,
    pub hyper_b1: Linear<T>,
    pub hyper_w2: Linear<T>,
    pub v1: Linear<T>,
    pub v2: Linear<T>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct MixerCache<T> {
    rows: usize,
    w1_pre: Vec<T>,
    b1: Vec<T>,
    pre: Vec<T>,
    hidden: Vec<T>,
    w2_pre: Vec<T>,
    v1_out: Vec<T>,
}

fn sign<T: Real>(x: T) -> T {
    if x > T::zero() {
        T::one()
    } else if x < T::zero() {
        -T::one()
    } else {
        T::zero()
    }
}

impl<T: Real> Mixer<T> {
    pub fn new<R: Rng>(
        prefix: &str,
        agents: usize,
        state_dim: usize,
        embed: usize,
        rng: &mut R,
    ) -> Self {
        Self {
            agents,
            state_dim,
            embed,
            hyper_w1: Linear::new(
                &format!("{prefix}.hyper_w1"),
                state_dim,
                agents * embed,
                rng,
            ),
            hyper_b1: Linear::new(&format!("{prefix}.hyper_b1"), state_dim, embed, rng),
            hyper_w2: Linear::new(&format!("{prefix}.hyper_w2"), state_dim, embed, rng),
            v1: Linear::new(&format!("{prefix}.v1"), state_dim, embed, rng),
            v2: Linear::new(&format!("{prefix}.v2"), embed, 1, rng),
        }
    }

    /// `Q_G[N]` from `q[N, K]` and the conditioning state `s[N, S]`.
    pub fn forward(&self, q: &[T], s: &[T], rows: usize, cache: &mut MixerCache<T>) -> Vec<T> {
        let (k, e) = (self.agents, self.embed);
        cache.rows = rows;
        cache.w1_pre.clear();
        cache.w1_pre.resize(rows * k * e, T::zero());
        cache.b1.clear();
        cache.b1.resize(rows * e, T::zero());
        cache.w2_pre.clear();
        cache.w2_pre.resize(rows * e, T::zero());
        cache.v1_out.clear();
        cache.v1_out.resize(rows * e, T::zero());
        self.hyper_w1.forward(s, rows, &mut cache.w1_pre);
        self.hyper_b1.forward(s, rows, &mut cache.b1);
        self.hyper_w2.forward(s, rows, &mut cache.w2_pre);
        self.v1.forward(s, rows, &mut cache.v1_out);
        relu(&mut cache.v1_out);
        let mut v = vec![T::zero(); rows];
        self.v2.forward(&cache.v1_out, rows, &mut v);
        cache.pre = cache.b1.clone();
        for n in 0..rows {
            for a in 0..k {
                let qa = q[n * k + a];
                for j in 0..e {
                    cache.pre[n * e + j] += qa * cache.w1_pre[(n * k + a) * e + j].abs();
                }
            }
        }
        cache.hidden = cache
            .pre
            .iter()
            .map(|&x| if x > T::zero() { x } else { x.exp() - T::one() })
            .collect();
        let mut out = v;
        for n in 0..rows {
            for j in 0..e {
                out[n] += cache.hidden[n * e + j] * cache.w2_pre[n * e + j].abs();
            }
        }
        out
    }

    /// Accumulates the parameter gradients; returns `(∂L/∂q [N, K], ∂L/∂s [N, S])`.
    pub fn backward(
        &mut self,
        q: &[T],
        s: &[T],
        cache: &MixerCache<T>,
        d_out: &[T],
    ) -> (Vec<T>, Vec<T>) {
        let (k, e, rows, sd) = (self.agents, self.embed, cache.rows, self.state_dim);
        let mut d_w2 = vec![T::zero(); rows * e];
        let mut d_pre = vec![T::zero(); rows * e];
        for n in 0..rows {
            for j in 0..e {
                let i = n * e + j;
                let w2 = cache.w2_pre[i];
                d_w2[i] = d_out[n] * cache.hidden[i] * sign(w2);
                let d_hidden = d_out[n] * w2.abs();
                let slope = if cache.pre[i] > T::zero() {
                    T::one()
                } else {
                    cache.hidden[i] + T::one()
                };
                d_pre[i] = d_hidden * slope;
            }
        }
        let mut dq = vec![T::zero(); rows * k];
        let mut d_w1 = vec![T::zero(); rows * k * e];
        for n in 0..rows {
            for a in 0..k {
                for j in 0..e {
                    let w = cache.w1_pre[(n * k + a) * e + j];
                    dq[n * k + a] += d_pre[n * e + j] * w.abs();
                    d_w1[(n * k + a) * e + j] = d_pre[n * e + j] * q[n * k + a] * sign(w);
                }
            }
        }
        let mut d_v1 = vec![T::zero(); rows * e];
        self.v2
            .backward(&cache.v1_out, d_out, rows, Some(&mut d_v1));
        relu_backward(&cache.v1_out, &mut d_v1);
        let mut ds = vec![T::zero(); rows * sd];
        let mut tmp = vec![T::zero(); rows * sd];
        self.v1.backward(s, &d_v1, rows, Some(&mut ds));
        for (layer, grad) in [
            (&mut self.hyper_w1, &d_w1),
            (&mut self.hyper_b1, &d_pre),
            (&mut self.hyper_w2, &d_w2),
        ] {
            layer.backward(s, grad, rows, Some(&mut tmp));
            for (a, b) in ds.iter_mut().zip(&tmp) {
                *a += *b;
            }
        }
        (dq, ds)
    }
}

impl<T: Real> Module<T> for Mixer<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        self.hyper_w1.visit(f);
        self.hyper_b1.visit(f);
        self.hyper_w2.visit(f);
        self.v1.visit(f);
        self.v2.visit(f);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        self.hyper_w1.visit_mut(f);
        self.hyper_b1.visit_mut(f);
        self.hyper_w2.visit_mut(f);
        self.v1.visit_mut(f);
        self.v2.visit_mut(f);
    }
}

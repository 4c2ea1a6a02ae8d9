//! Layer normalisation over the last dimension, `ε = 1e-5` as in PyTorch.

use crate::param::{Module, Param};
use crate::real::Real;

#[derive(Debug, Clone, PartialEq)]
pub struct LayerNorm<T> {
    pub weight: Param<T>,
    pub bias: Param<T>,
    pub dim: usize,
}

/// Normalised inputs and inverse standard deviations, for the backward pass.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LayerNormCache<T> {
    pub xhat: Vec<T>,
    pub inv_std: Vec<T>,
}

const EPS: f64 = 1e-5;

impl<T: Real> LayerNorm<T> {
    pub fn new(prefix: &str, dim: usize) -> Self {
        let mut weight = Param::zeros(format!("{prefix}.weight"), &[dim]);
        weight.value.iter_mut().for_each(|w| *w = T::one());
        Self {
            weight,
            bias: Param::zeros(format!("{prefix}.bias"), &[dim]),
            dim,
        }
    }

    pub fn forward(&self, x: &[T], rows: usize, cache: &mut LayerNormCache<T>, y: &mut [T]) {
        let d = self.dim;
        cache.xhat.resize(rows * d, T::zero());
        cache.inv_std.resize(rows, T::zero());
        let dn = T::of(d as f64);
        for r in 0..rows {
            let xr = &x[r * d..(r + 1) * d];
            let mean = xr.iter().fold(T::zero(), |s, &v| s + v) / dn;
            let var = xr
                .iter()
                .fold(T::zero(), |s, &v| s + (v - mean) * (v - mean))
                / dn;
            let inv = T::one() / (var + T::of(EPS)).sqrt();
            cache.inv_std[r] = inv;
            for j in 0..d {
                let xh = (xr[j] - mean) * inv;
                cache.xhat[r * d + j] = xh;
                y[r * d + j] = xh * self.weight.value[j] + self.bias.value[j];
            }
        }
    }

    pub fn backward(&mut self, cache: &LayerNormCache<T>, dy: &[T], rows: usize, dx: &mut [T]) {
        let d = self.dim;
        let dn = T::of(d as f64);
        for r in 0..rows {
            let (xh, g) = (&cache.xhat[r * d..(r + 1) * d], &dy[r * d..(r + 1) * d]);
            let mut mean_dxh = T::zero();
            let mut mean_dxh_xh = T::zero();
            for j in 0..d {
                self.weight.grad[j] += g[j] * xh[j];
                self.bias.grad[j] += g[j];
                let dxh = g[j] * self.weight.value[j];
                mean_dxh += dxh;
                mean_dxh_xh += dxh * xh[j];
            }
            mean_dxh /= dn;
            mean_dxh_xh /= dn;
            let inv = cache.inv_std[r];
            for j in 0..d {
                let dxh = g[j] * self.weight.value[j];
                dx[r * d + j] = inv * (dxh - mean_dxh - xh[j] * mean_dxh_xh);
            }
        }
    }
}

impl<T: Real> Module<T> for LayerNorm<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        f(&self.weight);
        f(&self.bias);
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        f(&mut self.weight);
        f(&mut self.bias);
    }
}

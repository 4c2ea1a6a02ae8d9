//! Parameters, the visitor that walks a network's parameters in a fixed order, Adam, and
//! gradient-norm clipping.

use rand::Rng;

use crate::real::Real;

/// One named parameter tensor and its gradient.
#[derive(Debug, Clone, PartialEq)]
pub struct Param<T> {
    /// Checkpoint key: the layer path, e.g. `agent.fc1.weight`.
    pub name: String,
    pub shape: Vec<usize>,
    pub value: Vec<T>,
    pub grad: Vec<T>,
}

impl<T: Real> Param<T> {
    pub fn zeros(name: impl Into<String>, shape: &[usize]) -> Self {
        let n = shape.iter().product();
        Self {
            name: name.into(),
            shape: shape.to_vec(),
            value: vec![T::zero(); n],
            grad: vec![T::zero(); n],
        }
    }

    /// Uniform in `[-bound, bound]`, as PyTorch initialises linear and recurrent layers.
    pub fn uniform<R: Rng>(
        name: impl Into<String>,
        shape: &[usize],
        bound: f64,
        rng: &mut R,
    ) -> Self {
        let mut p = Self::zeros(name, shape);
        for v in &mut p.value {
            *v = T::of((2.0 * rng.random::<f64>() - 1.0) * bound);
        }
        p
    }

    pub fn len(&self) -> usize {
        self.value.len()
    }

    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }
}

/// Something that owns parameters. Both visits go through the parameters in the same,
/// fixed order.
pub trait Module<T: Real> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>));
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>));

    fn zero_grad(&mut self) {
        self.visit_mut(&mut |p| p.grad.iter_mut().for_each(|g| *g = T::zero()));
    }

    /// Number of scalar parameters.
    fn param_count(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |p| n += p.len());
        n
    }

    /// `Σ g²` over every gradient.
    fn grad_sq_norm(&self) -> f64 {
        let mut s = 0.0;
        self.visit(&mut |p| s += p.grad.iter().map(|g| g.as_f64() * g.as_f64()).sum::<f64>());
        s
    }

    /// Whether every gradient is finite.
    fn grads_finite(&self) -> bool {
        let mut ok = true;
        self.visit(&mut |p| ok &= p.grad.iter().all(|g| g.is_finite()));
        ok
    }

    /// Scales the gradients so their joint norm is at most `max_norm`; returns the norm
    /// before clipping.
    fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let norm = self.grad_sq_norm().sqrt();
        if norm > max_norm {
            let s = T::of(max_norm / (norm + 1e-6));
            self.visit_mut(&mut |p| p.grad.iter_mut().for_each(|g| *g *= s));
        }
        norm
    }

    /// Every parameter value, flattened in visit order.
    fn flat_values(&self) -> Vec<T> {
        let mut out = Vec::new();
        self.visit(&mut |p| out.extend_from_slice(&p.value));
        out
    }

    /// Every gradient, flattened in visit order.
    fn flat_grads(&self) -> Vec<T> {
        let mut out = Vec::new();
        self.visit(&mut |p| out.extend_from_slice(&p.grad));
        out
    }

    /// Sets every parameter value from a flat vector in visit order.
    fn set_flat_values(&mut self, values: &[T]) {
        let mut i = 0;
        self.visit_mut(&mut |p| {
            let n = p.len();
            p.value.copy_from_slice(&values[i..i + n]);
            i += n;
        });
    }

    /// Copies every parameter value from a module of the same shape (a target sync).
    fn copy_values_from(&mut self, other: &Self)
    where
        Self: Sized,
    {
        let v = other.flat_values();
        self.set_flat_values(&v);
    }
}

/// Adam (Kingma & Ba) with PyTorch's defaults `β = (0.9, 0.999)`, `ε = 1e-8`.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam<T> {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Steps taken.
    pub step: u64,
    /// First and second moments, one per parameter in visit order.
    pub m: Vec<Vec<T>>,
    pub v: Vec<Vec<T>>,
}

impl<T: Real> Adam<T> {
    pub fn new<M: Module<T>>(module: &M, lr: f64) -> Self {
        let mut m = Vec::new();
        module.visit(&mut |p| m.push(vec![T::zero(); p.len()]));
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            v: m.clone(),
            m,
        }
    }

    /// One update of every parameter from its gradient.
    pub fn step<M: Module<T>>(&mut self, module: &mut M) {
        self.step += 1;
        let t = self.step as f64;
        let (b1, b2) = (T::of(self.beta1), T::of(self.beta2));
        let (one_b1, one_b2) = (T::of(1.0 - self.beta1), T::of(1.0 - self.beta2));
        let bias1 = 1.0 - self.beta1.powf(t);
        let bias2 = 1.0 - self.beta2.powf(t);
        let step_size = T::of(self.lr / bias1);
        let bias2_sqrt = T::of(bias2.sqrt());
        let eps = T::of(self.eps);
        let mut i = 0;
        let (ms, vs) = (&mut self.m, &mut self.v);
        module.visit_mut(&mut |p| {
            let (m, v) = (&mut ms[i], &mut vs[i]);
            for ((w, &g), (m, v)) in p
                .value
                .iter_mut()
                .zip(&p.grad)
                .zip(m.iter_mut().zip(v.iter_mut()))
            {
                *m = b1 * *m + one_b1 * g;
                *v = b2 * *v + one_b2 * g * g;
                *w -= step_size * *m / ((*v).sqrt() / bias2_sqrt + eps);
            }
            i += 1;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Two {
        a: Param<f64>,
        b: Param<f64>,
    }

    impl Module<f64> for Two {
        fn visit(&self, f: &mut dyn FnMut(&Param<f64>)) {
            f(&self.a);
            f(&self.b);
        }
        fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<f64>)) {
            f(&mut self.a);
            f(&mut self.b);
        }
    }

    #[test]
    fn adam_first_step_moves_each_weight_by_lr() {
        // After one step m̂ = g, v̂ = g², so every weight moves by lr·g/(|g| + ε) ≈ lr·sign(g).
        let mut net = Two {
            a: Param::zeros("a", &[2]),
            b: Param::zeros("b", &[1]),
        };
        net.a.grad = vec![3.0, -0.5];
        net.b.grad = vec![1e-3];
        let mut adam = Adam::new(&net, 0.01);
        adam.step(&mut net);
        assert!((net.a.value[0] + 0.01).abs() < 1e-9);
        assert!((net.a.value[1] - 0.01).abs() < 1e-9);
        assert!((net.b.value[0] + 0.01).abs() < 1e-7);
    }

    #[test]
    fn adam_second_step_matches_hand_value() {
        // g1 = 1, g2 = 2, lr = 0.1: m = 0.9·0.1 + 0.1·2 = 0.29, v = 0.999·0.001 + 0.001·4
        // = 0.004999; m̂ = 0.29/0.19 = 1.526_316, v̂ = 0.004999/0.001999 = 2.500_750;
        // Δ = 0.1·1.526_316/√2.500_750 = 0.096_518 (after the first step's 0.1).
        let mut net = Two {
            a: Param::zeros("a", &[1]),
            b: Param::zeros("b", &[1]),
        };
        let mut adam = Adam::new(&net, 0.1);
        net.a.grad = vec![1.0];
        adam.step(&mut net);
        net.a.grad = vec![2.0];
        adam.step(&mut net);
        let expected = -0.1 - 0.1 * (0.29 / 0.19) / (0.004_999f64 / 0.001_999).sqrt();
        assert!(
            (net.a.value[0] - expected).abs() < 1e-7,
            "{}",
            net.a.value[0]
        );
    }

    #[test]
    fn clipping_caps_the_joint_norm() {
        let mut net = Two {
            a: Param::zeros("a", &[2]),
            b: Param::zeros("b", &[1]),
        };
        net.a.grad = vec![3.0, 0.0];
        net.b.grad = vec![4.0];
        assert_eq!(net.clip_grad_norm(10.0), 5.0);
        assert_eq!(net.a.grad[0], 3.0, "under the cap nothing changes");
        net.clip_grad_norm(1.0);
        assert!((net.grad_sq_norm().sqrt() - 1.0).abs() < 1e-6);
        assert!((net.a.grad[0] / net.b.grad[0] - 0.75).abs() < 1e-12);
    }
}

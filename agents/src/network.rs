//! The local Q network `Linear → ReLU → GRUCell → Linear` (or, for the `no_rnn` ablation,
//! `Linear → ReLU → Linear → ReLU → Linear`), whose recurrent state (hidden layer) is the
//! agent's embedding χ.
//!
//! The first layer's input is the observation and the one-hot of the agent's previous
//! action; the one-hot enters as a column gather of the weight (no product with a mostly
//! zero vector), and is absent at t = 0.
//!
//! The head scores the joint actions `a = m·N + n` either with one output each
//! ([`Head::Joint`]) or as `Q(m, n) = Q_move(m) + Q_port(n)` ([`Head::Factorised`]), whose
//! greedy action is the best movement with the best port. A factorised head's previous
//! action enters as the two one-hots of its movement and port.

use armarl_nn::gru::{GruCache, GruCell};
use armarl_nn::linear::{Linear, relu, relu_backward};
use armarl_nn::{Module, Param, Real};
use rand::Rng;

/// The network's architecture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetKind {
    /// Recurrent: χ is the GRU state.
    Gru,
    /// Feed-forward (`no_rnn`): χ is the second hidden layer.
    Mlp,
}

impl NetKind {
    /// The name checkpoints and the CLI use.
    pub fn name(self) -> &'static str {
        match self {
            NetKind::Gru => "gru",
            NetKind::Mlp => "mlp",
        }
    }
}

/// How the output layer scores the joint actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Head {
    /// One output per action.
    Joint { actions: usize },
    /// One output per movement, then one per port: `Q(m·N + n) = out[m] + out[M + n]`.
    Factorised { movements: usize, ports: usize },
}

impl Head {
    /// Number of joint actions.
    pub fn actions(&self) -> usize {
        match *self {
            Self::Joint { actions } => actions,
            Self::Factorised { movements, ports } => movements * ports,
        }
    }

    /// Number of outputs (and of previous-action input columns).
    pub fn outputs(&self) -> usize {
        match *self {
            Self::Joint { actions } => actions,
            Self::Factorised { movements, ports } => movements + ports,
        }
    }

    /// The output rows whose sum is action `a`'s value.
    pub fn rows(&self, a: u32) -> (usize, Option<usize>) {
        match *self {
            Self::Joint { .. } => (a as usize, None),
            Self::Factorised { movements, ports } => {
                let a = a as usize;
                (a / ports, Some(movements + a % ports))
            }
        }
    }

    /// The value of action `a` from the outputs.
    pub fn value<T: Real>(&self, out: &[T], a: u32) -> T {
        match self.rows(a) {
            (r, None) => out[r],
            (r, Some(p)) => out[r] + out[p],
        }
    }

    /// The greedy action (the first of equal values).
    pub fn greedy<T: Real>(&self, out: &[T]) -> u32 {
        match *self {
            Self::Joint { actions } => argmax(&out[..actions]) as u32,
            Self::Factorised { movements, ports } => {
                let m = argmax(&out[..movements]);
                let n = argmax(&out[movements..movements + ports]);
                (m * ports + n) as u32
            }
        }
    }
}

pub use armarl_sim_world::argmax;

use armarl_protocol::contract::observation::{GAIN_REF_DB, GAIN_SCALE_DB, PORT_CONTRAST_DB};

/// A factorised head's port scorer shared by all ports: `Q_port(n) = out[M] + α · g_n`,
/// with `g_n` the observation's relative gain of port n (at `offset`), `out[M]` one
/// χ-dependent value common to every port and α one learned weight, starting at 0. Ports
/// are exchangeable — what tells them apart is their gain — so one weight learns from every
/// port's samples; with one output per port, each port's value must be learned from its
/// own few samples of the shared reward (and port identities carry no information).
/// The output rows `M + 1 ..` are then unused.
///
/// With a level term (`learning.port_level`) the scorer also prefers a received level:
/// `Q_port(n) = out[M] + α · g_n + out[M+1] · ℓ_n + β · ℓ_n²`, with `ℓ_n` port n's absolute
/// gain on the observation's level scale, `(|g(n)|²_dB + 100)/10`, rebuilt from its relative
/// gain and the mean level that follows the gains. With `β < 0` the best port is the one
/// nearest a level set by `α`, `β` and the χ-dependent `out[M+1]`; with `β = 0` it is
/// still the strongest port. A linear score can only rank ports by their own gain, so every
/// UAV takes its strongest port and drowns the weaker UAVs' reports in interference; a
/// level lets each UAV give up power it does not need (uplink power control learned from
/// the shared reward).
#[derive(Debug, Clone, PartialEq)]
pub struct PortGain<T> {
    pub offset: usize,
    /// N: the relative gains are `x[offset..offset + N]`, their mean level `x[offset + N]`.
    pub ports: usize,
    pub alpha: Param<T>,
    /// `β` of the level term, when there is one.
    pub beta: Option<Param<T>>,
}

/// Where a port scorer's level term starts: the received level it prefers (dB) and how
/// strongly (`−β`; 0 starts neutral, so that the strongest port wins).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelStart {
    pub level_db: f64,
    pub weight: f64,
}

/// `ℓ = rel · LEVEL_PER_CONTRAST + mean`: a relative port gain `(g_dB − mean_dB)/6` and the
/// mean level `(mean_dB + 100)/10` give the port's level `(g_dB + 100)/10`.
const LEVEL_PER_CONTRAST: f64 = PORT_CONTRAST_DB / GAIN_SCALE_DB;

impl<T: Real> PortGain<T> {
    /// The output row of the level term's χ-dependent coefficient `c` (`M+1`, after the
    /// shared row `M`), when there is a level term.
    fn level_row(&self, movements: usize) -> Option<usize> {
        self.beta.as_ref().map(|_| movements + 1)
    }

    /// Port n's level `ℓ_n` in observation row `x`.
    fn level(&self, x: &[T], n: usize) -> T {
        x[self.offset + n] * T::of(LEVEL_PER_CONTRAST) + x[self.offset + self.ports]
    }

    /// What port n adds to the shared value: `α g_n`, and with the level term
    /// `c ℓ_n + β ℓ_n²` (`c` the χ-dependent output `out[M+1]`).
    fn skip(&self, x: &[T], n: usize, c: T) -> T {
        let linear = self.alpha.value[0] * x[self.offset + n];
        match &self.beta {
            Some(beta) => {
                let l = self.level(x, n);
                linear + c * l + beta.value[0] * l * l
            }
            None => linear,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct QNet<T> {
    pub kind: NetKind,
    pub head: Head,
    pub obs_dim: usize,
    /// Number of outputs of the head.
    pub outputs: usize,
    pub hidden: usize,
    pub fc1: Linear<T>,
    pub rnn: Option<GruCell<T>>,
    pub mid: Option<Linear<T>>,
    pub out: Linear<T>,
    pub port_gain: Option<PortGain<T>>,
}

/// What a sequence forward pass keeps for the backward pass. Rows are time-major:
/// row `t·B + b`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Unroll<T> {
    pub batch: usize,
    pub slots: usize,
    /// Observations `[T·B, obs]`.
    pub x: Vec<T>,
    /// Previous actions (`None` at t = 0) `[T·B]`.
    pub prev: Vec<Option<u32>>,
    /// First hidden layer after ReLU `[T·B, H]`.
    pub h1: Vec<T>,
    /// χ `[(T+1)·B, H]`: row block 0 is the initial state (zeros), block t+1 is χ_t.
    pub chi: Vec<T>,
    pub caches: Vec<GruCache<T>>,
}

impl<T> Unroll<T> {
    /// χ_t of batch row b.
    pub fn chi_at(&self, t: usize, b: usize) -> &[T] {
        let h = self.chi.len() / ((self.slots + 1) * self.batch);
        let row = (t + 1) * self.batch + b;
        &self.chi[row * h..(row + 1) * h]
    }
}

impl<T: Real> QNet<T> {
    pub fn new<R: Rng>(
        kind: NetKind,
        head: Head,
        obs_dim: usize,
        hidden: usize,
        rng: &mut R,
    ) -> Self {
        let outputs = head.outputs();
        let fc1 = Linear::new("agent.fc1", obs_dim + outputs, hidden, rng);
        let (rnn, mid) = match kind {
            NetKind::Gru => (Some(GruCell::new("agent.rnn", hidden, hidden, rng)), None),
            NetKind::Mlp => (None, Some(Linear::new("agent.mid", hidden, hidden, rng))),
        };
        let out = Linear::new("agent.out", hidden, outputs, rng);
        Self {
            kind,
            head,
            obs_dim,
            outputs,
            hidden,
            fc1,
            rnn,
            mid,
            out,
            port_gain: None,
        }
    }

    /// Adds the port-gain skip connection (a factorised head only; the port gains start at
    /// `offset` of the observation, and their mean level follows them); with `level`, also
    /// the level term of [`PortGain`] (two ports at least, since it uses output row `M+1`),
    /// started as [`LevelStart`] says.
    pub fn with_port_gain(mut self, offset: usize, level: Option<LevelStart>) -> Self {
        if let Head::Factorised { movements, ports } = self.head {
            assert!(
                offset + ports < self.obs_dim,
                "port gains and their mean level lie inside the observation"
            );
            let beta = level.filter(|_| ports >= 2).map(|start| {
                // β = −w and c(χ) = 2wℓ₀ (row M+1's weights 0, its bias 2wℓ₀): the score
                // −w(ℓ − ℓ₀)² + const, highest at ℓ₀.
                let l0 = (start.level_db + GAIN_REF_DB) / GAIN_SCALE_DB;
                let row = movements + 1;
                let h = self.hidden;
                self.out.weight.value[row * h..(row + 1) * h].fill(T::zero());
                self.out.bias.value[row] = T::of(2.0 * start.weight * l0);
                let mut beta = Param::zeros("agent.port_level", &[1]);
                beta.value[0] = T::of(-start.weight);
                beta
            });
            self.port_gain = Some(PortGain {
                offset,
                ports,
                alpha: Param::zeros("agent.port_gain", &[1]),
                beta,
            });
        }
        self
    }

    /// With the shared port scorer, rewrites the port outputs of one row `q` as
    /// [`PortGain`]'s `Q_port(n)` for observation row `x`.
    fn add_port_gain(&self, x: &[T], q: &mut [T]) {
        if let (Some(pg), Head::Factorised { movements, ports }) = (&self.port_gain, self.head) {
            let shared = q[movements];
            let level = pg.level_row(movements).map_or(T::zero(), |r| q[r]);
            for n in 0..ports {
                q[movements + n] = shared + pg.skip(x, n, level);
            }
        }
    }

    /// The output row whose value enters port row `p`'s value (`p` itself, or the shared
    /// row with the shared scorer).
    fn port_source(&self, p: usize) -> usize {
        match (&self.port_gain, self.head) {
            (Some(_), Head::Factorised { movements, .. }) => movements,
            _ => p,
        }
    }

    /// First layer for `rows` rows: `ReLU(W_o x + W_a[:, prev] + b)`.
    fn first_layer(&self, x: &[T], prev: &[Option<u32>], rows: usize, h1: &mut [T]) {
        let h = self.hidden;
        self.fc1.forward_cols(x, rows, self.obs_dim, h1);
        let stride = self.obs_dim + self.outputs;
        for (r, p) in prev.iter().enumerate().take(rows) {
            if let Some(a) = *p {
                let (c1, c2) = self.head.rows(a);
                for col in std::iter::once(c1).chain(c2) {
                    let col = self.obs_dim + col;
                    for j in 0..h {
                        h1[r * h + j] += self.fc1.weight.value[j * stride + col];
                    }
                }
            }
        }
        relu(&mut h1[..rows * h]);
    }

    /// χ from h1 for the feed-forward kind.
    fn mid_layer(&self, h1: &[T], rows: usize, chi: &mut [T]) {
        if let Some(mid) = &self.mid {
            mid.forward(h1, rows, chi);
            relu(&mut chi[..rows * self.hidden]);
        }
    }

    /// One acting step for one agent: returns the head's outputs (see [`Head::value`]) and
    /// updates the carried state `chi` (`[H]`, zeros at the episode start).
    pub fn act_step(&self, obs: &[T], prev: Option<u32>, chi: &mut [T]) -> Vec<T> {
        let h = self.hidden;
        let mut h1 = vec![T::zero(); h];
        self.first_layer(obs, &[prev], 1, &mut h1);
        let mut next = vec![T::zero(); h];
        match &self.rnn {
            Some(rnn) => rnn.step(&h1, chi, 1, &mut GruCache::default(), &mut next),
            None => self.mid_layer(&h1, 1, &mut next),
        }
        chi.copy_from_slice(&next);
        let mut q = vec![T::zero(); self.outputs];
        self.out.forward(chi, 1, &mut q);
        self.add_port_gain(obs, &mut q);
        q
    }

    /// Runs the network over `slots` steps of `batch` episodes (time-major inputs).
    pub fn unroll(
        &self,
        x: Vec<T>,
        prev: Vec<Option<u32>>,
        batch: usize,
        slots: usize,
    ) -> Unroll<T> {
        let (h, rows) = (self.hidden, batch * slots);
        let mut h1 = vec![T::zero(); rows * h];
        self.first_layer(&x, &prev, rows, &mut h1);
        let mut chi = vec![T::zero(); (slots + 1) * batch * h];
        let mut caches = Vec::new();
        match &self.rnn {
            Some(rnn) => {
                for t in 0..slots {
                    let mut cache = GruCache::default();
                    let (before, after) = chi.split_at_mut((t + 1) * batch * h);
                    rnn.step(
                        &h1[t * batch * h..(t + 1) * batch * h],
                        &before[t * batch * h..],
                        batch,
                        &mut cache,
                        &mut after[..batch * h],
                    );
                    caches.push(cache);
                }
            }
            None => self.mid_layer(&h1, rows, &mut chi[batch * h..]),
        }
        Unroll {
            batch,
            slots,
            x,
            prev,
            h1,
            chi,
            caches,
        }
    }

    /// The head's outputs for every row `[T·B, outputs]` (time-major).
    pub fn all_q(&self, u: &Unroll<T>) -> Vec<T> {
        let rows = u.batch * u.slots;
        let mut q = vec![T::zero(); rows * self.outputs];
        self.out
            .forward(&u.chi[u.batch * self.hidden..], rows, &mut q);
        if self.port_gain.is_some() {
            let (d, o) = (self.obs_dim, self.outputs);
            for r in 0..rows {
                self.add_port_gain(&u.x[r * d..(r + 1) * d], &mut q[r * o..(r + 1) * o]);
            }
        }
        q
    }

    /// The Q value of action `a` at χ with observation `x` (one or two output rows, a
    /// gather).
    pub fn q_of(&self, chi: &[T], x: &[T], a: u32) -> T {
        let row = |r: usize| {
            let w = &self.out.weight.value[r * self.hidden..(r + 1) * self.hidden];
            w.iter()
                .zip(chi)
                .fold(self.out.bias.value[r], |s, (&w, &x)| s + w * x)
        };
        match self.head.rows(a) {
            (r, None) => row(r),
            (r, Some(p)) => {
                let skip = match (&self.port_gain, self.head) {
                    (Some(pg), Head::Factorised { movements, .. }) => {
                        let c = pg.level_row(movements).map_or(T::zero(), row);
                        pg.skip(x, p - movements, c)
                    }
                    _ => T::zero(),
                };
                row(r) + row(self.port_source(p)) + skip
            }
        }
    }

    /// Backward through the unroll from `∂L/∂Q(taken)` (`dq[t·B + b]`, with the taken
    /// actions) and `∂L/∂χ` (`dchi[(t·B + b)·H ..]`); accumulates every parameter gradient.
    pub fn backward(&mut self, u: &mut Unroll<T>, taken: &[u32], dq: &[T], dchi: &[T]) {
        let (h, b, slots) = (self.hidden, u.batch, u.slots);
        let rows = b * slots;
        // ∂L/∂χ_t in total from the Q head and from the BS; the output layer's gradient
        // is a gather on the taken actions.
        let mut d_chi = dchi[..rows * h].to_vec();
        for r in 0..rows {
            let g = dq[r];
            if g == T::zero() {
                continue;
            }
            let chi = &u.chi[(b + r) * h..(b + r + 1) * h];
            let (a1, a2) = self.head.rows(taken[r]);
            // The level term's χ-dependent coefficient `out[M+1]` enters with weight ℓ_p.
            let mut level_row = None;
            if let (Some(pg), Some(p), Head::Factorised { movements, .. }) =
                (&mut self.port_gain, a2, self.head)
            {
                let x = &u.x[r * self.obs_dim..(r + 1) * self.obs_dim];
                let n = p - movements;
                pg.alpha.grad[0] += g * x[pg.offset + n];
                let (l, row) = (pg.level(x, n), pg.level_row(movements));
                if let (Some(row), Some(beta)) = (row, &mut pg.beta) {
                    beta.grad[0] += g * l * l;
                    level_row = Some((row, g * l));
                }
            }
            let a2 = a2.map(|p| self.port_source(p));
            let rows_in = std::iter::once(a1).chain(a2).map(|a| (a, g));
            for (a, g) in rows_in.chain(level_row) {
                self.out.bias.grad[a] += g;
                for j in 0..h {
                    self.out.weight.grad[a * h + j] += g * chi[j];
                    d_chi[r * h + j] += g * self.out.weight.value[a * h + j];
                }
            }
        }
        let mut d_h1 = vec![T::zero(); rows * h];
        match (&mut self.rnn, &mut self.mid) {
            (Some(rnn), _) => {
                let g3 = 3 * h;
                let mut d_gi = vec![T::zero(); rows * g3];
                let mut d_gh = vec![T::zero(); rows * g3];
                let mut carry = vec![T::zero(); b * h];
                let mut d_prev = vec![T::zero(); b * h];
                for t in (0..slots).rev() {
                    let block = t * b * h..(t + 1) * b * h;
                    for (c, d) in carry.iter_mut().zip(&d_chi[block.clone()]) {
                        *c += *d;
                    }
                    let cache = &mut u.caches[t];
                    rnn.backward_step(
                        &u.chi[block.clone()],
                        &carry,
                        b,
                        cache,
                        &mut d_prev,
                        Some(&mut d_h1[block]),
                    );
                    d_gi[t * b * g3..(t + 1) * b * g3].copy_from_slice(&cache.d_gi);
                    d_gh[t * b * g3..(t + 1) * b * g3].copy_from_slice(&cache.d_gh);
                    std::mem::swap(&mut carry, &mut d_prev);
                }
                rnn.accumulate_weight_grads(&u.h1, &u.chi[..rows * h], &d_gi, &d_gh, rows);
            }
            (None, Some(mid)) => {
                relu_backward(&u.chi[b * h..], &mut d_chi);
                mid.backward(&u.h1, &d_chi, rows, Some(&mut d_h1));
            }
            (None, None) => unreachable!("a QNet has a recurrent or a middle layer"),
        }
        relu_backward(&u.h1, &mut d_h1);
        self.fc1
            .backward_cols(&u.x, &d_h1, rows, self.obs_dim, None);
        let stride = self.obs_dim + self.outputs;
        for (r, p) in u.prev.iter().enumerate() {
            if let Some(a) = *p {
                let (c1, c2) = self.head.rows(a);
                for col in std::iter::once(c1).chain(c2) {
                    let col = self.obs_dim + col;
                    for j in 0..h {
                        self.fc1.weight.grad[j * stride + col] += d_h1[r * h + j];
                    }
                }
            }
        }
    }
}

impl<T: Real> Module<T> for QNet<T> {
    fn visit(&self, f: &mut dyn FnMut(&Param<T>)) {
        self.fc1.visit(f);
        if let Some(r) = &self.rnn {
            r.visit(f);
        }
        if let Some(m) = &self.mid {
            m.visit(f);
        }
        self.out.visit(f);
        if let Some(pg) = &self.port_gain {
            f(&pg.alpha);
            if let Some(beta) = &pg.beta {
                f(beta);
            }
        }
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        self.fc1.visit_mut(f);
        if let Some(r) = &mut self.rnn {
            r.visit_mut(f);
        }
        if let Some(m) = &mut self.mid {
            m.visit_mut(f);
        }
        self.out.visit_mut(f);
        if let Some(pg) = &mut self.port_gain {
            f(&mut pg.alpha);
            if let Some(beta) = &mut pg.beta {
                f(beta);
            }
        }
    }
}

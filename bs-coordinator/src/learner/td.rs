//! The weighted TD loss of eq. loss_updated, with the targets inside each episode.

use armarl_nn::Real;

fn weight<T: Real>(diff: T, delta: T) -> T {
    if diff < T::zero() { T::one() } else { delta }
}

/// The weighted TD loss of eq. loss_updated over rows `b·T + t`, averaged over the rows.
pub(super) struct Td<T> {
    pub(super) loss: f64,
    /// `∂loss/∂q` per row.
    pub(super) grad: Vec<T>,
    pub(super) mean_q: f64,
    pub(super) mean_target: f64,
}

/// `mean_n w_n (q_n − y_n)²` with `y = r + γ·q_next_target` within an episode (the last slot
/// is terminal) and `w = 1` where `q − y < 0`, else `δ`.
pub(super) fn weighted_td<T: Real>(
    q: &[T],
    q_target: &[T],
    rewards: &[T],
    slots: usize,
    gamma: T,
    delta: T,
) -> Td<T> {
    let rows = q.len();
    let scale = T::of(2.0 / rows as f64);
    let mut td = Td {
        loss: 0.0,
        grad: vec![T::zero(); rows],
        mean_q: 0.0,
        mean_target: 0.0,
    };
    for n in 0..rows {
        let y = if (n % slots) + 1 < slots {
            rewards[n] + gamma * q_target[n + 1]
        } else {
            rewards[n]
        };
        let diff = q[n] - y;
        let w = weight(diff, delta);
        td.loss += (w * diff * diff).as_f64();
        td.grad[n] = scale * w * diff;
        td.mean_q += q[n].as_f64();
        td.mean_target += y.as_f64();
    }
    let n = rows as f64;
    td.loss /= n;
    td.mean_q /= n;
    td.mean_target /= n;
    td
}

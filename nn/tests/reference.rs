//! The layers against reference values computed independently (numpy + autograd, see
//! `nn/reference/`), and finite-difference checks of every backward pass.

use armarl_nn::attention::{AttentionCache, BandAttention, TokenShape};
use armarl_nn::gradcheck::{assert_close, max_relative_error, max_relative_error_input, reference};
use armarl_nn::gru::{GruCache, GruCell};
use armarl_nn::layer_norm::{LayerNorm, LayerNormCache};
use armarl_nn::linear::Linear;
use armarl_nn::{Module, Param};
use rand::SeedableRng;

fn set(p: &mut Param<f64>, v: Vec<f64>) {
    assert_eq!(p.value.len(), v.len(), "{}", p.name);
    p.value = v;
}

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(0)
}

#[test]
fn gru_cell_matches_the_reference() {
    let mut cell = GruCell::<f64>::new("gru", 3, 4, &mut rng());
    set(&mut cell.w_ih, reference("gru.w_ih"));
    set(&mut cell.w_hh, reference("gru.w_hh"));
    set(&mut cell.b_ih, reference("gru.b_ih"));
    set(&mut cell.b_hh, reference("gru.b_hh"));
    let (x, h, g) = (reference("gru.x"), reference("gru.h"), reference("gru.G"));
    let mut cache = GruCache::default();
    let mut h_new = vec![0.0; 8];
    cell.step(&x, &h, 2, &mut cache, &mut h_new);
    assert_close(&h_new, &reference("gru.h_new"), "h_new");
    let mut dh = vec![0.0; 8];
    let mut dx = vec![0.0; 6];
    cell.zero_grad();
    cell.backward_step(&h, &g, 2, &mut cache, &mut dh, Some(&mut dx));
    let (d_gi, d_gh) = (cache.d_gi.clone(), cache.d_gh.clone());
    cell.accumulate_weight_grads(&x, &h, &d_gi, &d_gh, 2);
    assert_close(&dx, &reference("gru.grad.x"), "dx");
    assert_close(&dh, &reference("gru.grad.h"), "dh");
    assert_close(&cell.w_ih.grad, &reference("gru.grad.w_ih"), "dW_ih");
    assert_close(&cell.w_hh.grad, &reference("gru.grad.w_hh"), "dW_hh");
    assert_close(&cell.b_ih.grad, &reference("gru.grad.b_ih"), "db_ih");
    assert_close(&cell.b_hh.grad, &reference("gru.grad.b_hh"), "db_hh");
}

fn set_linear(l: &mut Linear<f64>, w: &str, b: &str) {
    set(&mut l.weight, reference(w));
    set(&mut l.bias, reference(b));
}

#[test]
fn band_attention_matches_the_reference() {
    let mut att = BandAttention::<f64>::new("att", 4, 2, 2, &mut rng());
    set_linear(&mut att.q, "attention.wq", "attention.bq");
    set_linear(&mut att.k, "attention.wk", "attention.bk");
    set_linear(&mut att.v, "attention.wv", "attention.bv");
    set_linear(&mut att.out, "attention.wo", "attention.bo");
    let shape = TokenShape {
        batch: 1,
        slots: 3,
        agents: 2,
    };
    let x = reference("attention.x");
    let g = reference("attention.G");
    let mut cache = AttentionCache::default();
    let mut y = vec![0.0; 24];
    att.forward(&x, shape, &mut cache, &mut y);
    assert_close(&y, &reference("attention.y"), "y");
    att.zero_grad();
    let mut dx = vec![0.0; 24];
    att.backward(&x, shape, &cache, &g, &mut dx);
    assert_close(&dx, &reference("attention.grad.x"), "dx");
    for (p, key) in [
        (&att.q.weight, "wq"),
        (&att.q.bias, "bq"),
        (&att.k.weight, "wk"),
        (&att.v.weight, "wv"),
        (&att.v.bias, "bv"),
        (&att.out.weight, "wo"),
        (&att.out.bias, "bo"),
    ] {
        assert_close(&p.grad, &reference(&format!("attention.grad.{key}")), key);
    }
    // A bias added to every key shifts all scores of a query alike: its gradient is 0.
    assert!(att.k.bias.grad.iter().all(|g| g.abs() < 1e-12));
}

/// Loss `Σ y ⊙ G` of a layer with fixed inputs, for finite differences.
fn weighted_sum(y: &[f64], g: &[f64]) -> f64 {
    y.iter().zip(g).map(|(a, b)| a * b).sum()
}

fn pattern(n: usize, seed: f64) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 * (0.7 * i as f64 + seed).sin())
        .collect()
}

#[test]
fn band_attention_gradients_match_finite_differences_over_a_batch() {
    // Two episodes, 5 slots, 3 agents, 2 heads of 4, band 3.
    let shape = TokenShape {
        batch: 2,
        slots: 5,
        agents: 3,
    };
    let n = shape.tokens();
    let mut att = BandAttention::<f64>::new("att", 8, 2, 3, &mut rng());
    let x = pattern(n * 8, 0.3);
    let g = pattern(n * 8, 1.1);
    let forward = |a: &BandAttention<f64>, x: &[f64]| {
        let mut c = AttentionCache::default();
        let mut y = vec![0.0; n * 8];
        a.forward(x, shape, &mut c, &mut y);
        (y, c)
    };
    let (_, cache) = forward(&att, &x);
    att.zero_grad();
    let mut dx = vec![0.0; n * 8];
    att.backward(&x, shape, &cache, &g, &mut dx);
    let grads = att.flat_grads();
    let e = max_relative_error(&mut att, &grads, 1e-5, 1e-4, |a| {
        weighted_sum(&forward(a, &x).0, &g)
    });
    assert!(e < 1e-6, "parameters: {e}");
    let e = max_relative_error_input(&x, &dx, 1e-5, 1e-6, |x| {
        weighted_sum(&forward(&att, x).0, &g)
    });
    assert!(e < 1e-6, "inputs: {e}");
}

#[test]
fn attention_respects_the_band() {
    // Changing a token at slot 0 changes outputs at slots 0..band−1 only.
    let shape = TokenShape {
        batch: 1,
        slots: 6,
        agents: 2,
    };
    let att = BandAttention::<f64>::new("att", 4, 2, 3, &mut rng());
    let x = pattern(shape.tokens() * 4, 0.9);
    let run = |x: &[f64]| {
        let mut c = AttentionCache::default();
        let mut y = vec![0.0; x.len()];
        att.forward(x, shape, &mut c, &mut y);
        y
    };
    let y0 = run(&x);
    let mut x1 = x.clone();
    x1[0] += 1.0;
    let y1 = run(&x1);
    for slot in 0..6 {
        let range = slot * 8..(slot + 1) * 8;
        let changed = y0[range.clone()]
            .iter()
            .zip(&y1[range])
            .any(|(a, b)| a != b);
        assert_eq!(changed, slot < 3, "slot {slot}");
    }
}

#[test]
fn gru_through_time_matches_finite_differences() {
    // Three steps of a GRU, loss Σ_t h_t ⊙ G_t; backward through time with the sequence's
    // weight gradients accumulated in one product.
    let (b, i_dim, h_dim, steps) = (2, 3, 5, 3);
    let mut cell = GruCell::<f64>::new("gru", i_dim, h_dim, &mut rng());
    let xs = pattern(steps * b * i_dim, 0.2);
    let gs = pattern(steps * b * h_dim, 2.2);
    let unroll = |c: &GruCell<f64>| {
        let mut hs = vec![vec![0.0; b * h_dim]];
        let mut caches = Vec::new();
        for t in 0..steps {
            let mut cache = GruCache::default();
            let mut h = vec![0.0; b * h_dim];
            c.step(
                &xs[t * b * i_dim..(t + 1) * b * i_dim],
                &hs[t],
                b,
                &mut cache,
                &mut h,
            );
            hs.push(h);
            caches.push(cache);
        }
        (hs, caches)
    };
    let loss = |c: &GruCell<f64>| {
        let (hs, _) = unroll(c);
        (0..steps)
            .map(|t| weighted_sum(&hs[t + 1], &gs[t * b * h_dim..(t + 1) * b * h_dim]))
            .sum()
    };
    let (hs, mut caches) = unroll(&cell);
    cell.zero_grad();
    let mut carry = vec![0.0; b * h_dim];
    let mut d_gi = vec![0.0; steps * b * 3 * h_dim];
    let mut d_gh = vec![0.0; steps * b * 3 * h_dim];
    for t in (0..steps).rev() {
        let dh_new: Vec<f64> = carry
            .iter()
            .zip(&gs[t * b * h_dim..])
            .map(|(a, g)| a + g)
            .collect();
        let mut dh = vec![0.0; b * h_dim];
        cell.backward_step(&hs[t], &dh_new, b, &mut caches[t], &mut dh, None);
        d_gi[t * b * 3 * h_dim..(t + 1) * b * 3 * h_dim].copy_from_slice(&caches[t].d_gi);
        d_gh[t * b * 3 * h_dim..(t + 1) * b * 3 * h_dim].copy_from_slice(&caches[t].d_gh);
        carry = dh;
    }
    let h_prev: Vec<f64> = hs[..steps].concat();
    cell.accumulate_weight_grads(&xs, &h_prev, &d_gi, &d_gh, steps * b);
    let grads = cell.flat_grads();
    let e = max_relative_error(&mut cell, &grads, 1e-6, 1e-7, loss);
    assert!(e < 1e-6, "{e}");
}

#[test]
fn linear_and_layer_norm_match_finite_differences() {
    let (rows, d) = (4, 6);
    let x = pattern(rows * d, 0.4);
    let g = pattern(rows * 3, 1.7);
    let mut lin = Linear::<f64>::new("lin", d, 3, &mut rng());
    let mut y = vec![0.0; rows * 3];
    lin.forward(&x, rows, &mut y);
    lin.zero_grad();
    let mut dx = vec![0.0; rows * d];
    lin.backward(&x, &g, rows, Some(&mut dx));
    let grads = lin.flat_grads();
    let run = |l: &Linear<f64>, x: &[f64]| {
        let mut y = vec![0.0; rows * 3];
        l.forward(x, rows, &mut y);
        weighted_sum(&y, &g)
    };
    assert!(max_relative_error(&mut lin, &grads, 1e-6, 1e-8, |l| run(l, &x)) < 1e-7);
    assert!(max_relative_error_input(&x, &dx, 1e-6, 1e-8, |x| run(&lin, x)) < 1e-7);

    let mut ln = LayerNorm::<f64>::new("ln", d);
    ln.weight.value = pattern(d, 3.0).iter().map(|v| 1.0 + v).collect();
    ln.bias.value = pattern(d, 4.0);
    let gl = pattern(rows * d, 5.0);
    let run = |l: &LayerNorm<f64>, x: &[f64]| {
        let mut c = LayerNormCache::default();
        let mut y = vec![0.0; rows * d];
        l.forward(x, rows, &mut c, &mut y);
        (weighted_sum(&y, &gl), c)
    };
    let (_, cache) = run(&ln, &x);
    ln.zero_grad();
    let mut dx = vec![0.0; rows * d];
    ln.backward(&cache, &gl, rows, &mut dx);
    let grads = ln.flat_grads();
    assert!(max_relative_error(&mut ln, &grads, 1e-6, 1e-8, |l| run(l, &x).0) < 1e-6);
    assert!(max_relative_error_input(&x, &dx, 1e-6, 1e-8, |x| run(&ln, x).0) < 1e-6);
}

#[test]
fn partial_columns_forward_and_backward() {
    // forward_cols uses only the first `cols` input columns; the rest stay untouched.
    let mut lin = Linear::<f64>::new("lin", 5, 2, &mut rng());
    let x = pattern(3 * 3, 0.1);
    let mut y = vec![0.0; 6];
    lin.forward_cols(&x, 3, 3, &mut y);
    let mut padded = Vec::new();
    for r in x.chunks(3) {
        padded.extend_from_slice(r);
        padded.extend_from_slice(&[0.0, 0.0]);
    }
    let mut y_full = vec![0.0; 6];
    lin.forward(&padded, 3, &mut y_full);
    assert_close(&y, &y_full, "forward_cols");
    lin.zero_grad();
    let dy = pattern(6, 0.5);
    lin.backward_cols(&x, &dy, 3, 3, None);
    let partial = lin.weight.grad.clone();
    lin.zero_grad();
    lin.backward(&padded, &dy, 3, None);
    assert_close(&partial, &lin.weight.grad, "backward_cols");
}

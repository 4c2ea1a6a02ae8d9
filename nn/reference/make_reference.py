"""Independent float64 reference values (forward + gradients) for the hand-written NN layers.

Autodiff package: HIPS autograd 1.9.1 (pip install autograd), numpy 2.4.6, Python 3.11.
Gradients come from autograd.grad; nothing is derived by hand.
Re-run:   pip install autograd && python3 make_reference.py
Writes:   reference.json next to this script (flat object, arrays flattened row-major,
          each with a sibling "<name>_shape" key).
Self-check: every gradient entry is compared to a central finite difference
          (rtol 1e-6, atol 1e-9); the script aborts if any disagrees.
Note: attention.grad.bk is analytically zero (a key bias shifts all scores of a query
          equally; softmax is shift-invariant), so it holds ~1e-19 round-off values.
"""
import json
import os

import autograd.numpy as np
import numpy as onp
from autograd import grad


def fill(n, seed, shape=None):
    a = onp.array([0.5 * onp.sin(0.7 * i + seed) for i in range(n)], dtype=onp.float64)
    return a.reshape(shape if shape is not None else (n,))


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def linear(x, w, b):  # PyTorch convention: W is [out, in]
    return np.dot(x, w.T) + b


# ---------------------------------------------------------------- GRU cell
def gru_forward(p):
    H = p["h"].shape[1]
    gi = linear(p["x"], p["w_ih"], p["b_ih"])
    gh = linear(p["h"], p["w_hh"], p["b_hh"])
    r = sigmoid(gi[:, :H] + gh[:, :H])
    z = sigmoid(gi[:, H:2 * H] + gh[:, H:2 * H])
    n = np.tanh(gi[:, 2 * H:] + r * gh[:, 2 * H:])
    return (1.0 - z) * n + z * p["h"]


gru_params = {"x": fill(6, 1.0, (2, 3)), "h": fill(8, 2.0, (2, 4)),
              "w_ih": fill(36, 3.0, (12, 3)), "w_hh": fill(48, 4.0, (12, 4)),
              "b_ih": fill(12, 5.0), "b_hh": fill(12, 6.0)}
gru_G = fill(8, 7.0, (2, 4))


# ------------------------------------------------ banded multi-head attention
T, K, D, U, DH, TH = 3, 2, 4, 2, 2, 2
slot = onp.repeat(onp.arange(T), K)                       # slot of flattened token t*K + k
MASK = ((slot[None, :] <= slot[:, None]) & (slot[None, :] > slot[:, None] - TH)).astype(onp.float64)


def attention_forward(p):
    X = np.reshape(p["x"], (T * K, D))
    Q = linear(X, p["wq"], p["bq"])
    Kt = linear(X, p["wk"], p["bk"])
    V = linear(X, p["wv"], p["bv"])
    heads = []
    for u in range(U):
        cols = slice(u * DH, (u + 1) * DH)
        s = np.dot(Q[:, cols], Kt[:, cols].T) / np.sqrt(DH)    # [query, key]
        s = s - np.max(s, axis=1, keepdims=True)                # constant shift, softmax-invariant
        e = np.exp(s) * MASK                                    # disallowed keys get weight 0
        alpha = e / np.sum(e, axis=1, keepdims=True)
        heads.append(np.dot(alpha, V[:, cols]))
    O = np.concatenate(heads, axis=1)
    return np.reshape(linear(O, p["wo"], p["bo"]), (T, K, D))


attention_params = {"x": fill(24, 1.5, (T, K, D)),
                    "wq": fill(16, 2.5, (4, 4)), "bq": fill(4, 3.5),
                    "wk": fill(16, 4.5, (4, 4)), "bk": fill(4, 5.5),
                    "wv": fill(16, 6.5, (4, 4)), "bv": fill(4, 7.5),
                    "wo": fill(16, 8.5, (4, 4)), "bo": fill(4, 9.5)}
attention_G = fill(24, 10.5, (T, K, D))


# ---------------------------------------------------------------- QMIX mixer
MN, MK, ME = 2, 3, 2


def elu(x):
    return np.where(x > 0, x, np.exp(np.minimum(x, 0.0)) - 1.0)


def mixer_forward(p):
    s, q = p["s"], p["q"]
    w1 = np.reshape(np.abs(linear(s, p["hyper_w1.weight"], p["hyper_w1.bias"])), (MN, MK, ME))
    b1 = linear(s, p["hyper_b1.weight"], p["hyper_b1.bias"])
    w2 = np.abs(linear(s, p["hyper_w2.weight"], p["hyper_w2.bias"]))
    v = linear(np.maximum(linear(s, p["v1.weight"], p["v1.bias"]), 0.0), p["v2.weight"], p["v2.bias"])
    hidden = elu(np.sum(q[:, :, None] * w1, axis=1) + b1)     # [N, E]
    return np.sum(hidden * w2, axis=1) + v[:, 0]              # [N]


mixer_params = {"q": fill(6, 0.3, (2, 3)), "s": fill(8, 1.3, (2, 4)),
                "hyper_w1.weight": fill(24, 2.3, (6, 4)), "hyper_w1.bias": fill(6, 3.3),
                "hyper_b1.weight": fill(8, 4.3, (2, 4)), "hyper_b1.bias": fill(2, 5.3),
                "hyper_w2.weight": fill(8, 6.3, (2, 4)), "hyper_w2.bias": fill(2, 7.3),
                "v1.weight": fill(8, 8.3, (2, 4)), "v1.bias": fill(2, 9.3),
                "v2.weight": fill(2, 10.3, (1, 2)), "v2.bias": fill(1, 11.3)}
mixer_g = fill(2, 12.3)


# ---------------------------------------------------------------- driver
def check_fd(loss, params, grads, eps=1e-5):
    """Central finite difference of every entry of every parameter vs. autograd."""
    worst = 0.0
    for name, val in params.items():
        for idx in onp.ndindex(val.shape):
            plus = {k: v.copy() for k, v in params.items()}
            minus = {k: v.copy() for k, v in params.items()}
            plus[name][idx] += eps
            minus[name][idx] -= eps
            fd = (loss(plus) - loss(minus)) / (2 * eps)
            ad = grads[name][idx]
            assert onp.isclose(fd, ad, rtol=1e-6, atol=1e-9), (name, idx, fd, ad)
            if abs(ad) > 1e-6:  # relative error only meaningful away from zero
                worst = max(worst, abs(fd - ad) / abs(ad))
    return worst


def put(out, key, arr):
    arr = onp.asarray(arr, dtype=onp.float64)
    out[key] = [float(v) for v in arr.ravel()]   # json writes repr(float): full float64 precision
    out[key + "_shape"] = list(arr.shape)


CASES = [  # (case, forward, params, cotangent name, cotangent, output key)
    ("gru", gru_forward, gru_params, "G", gru_G, "h_new"),
    ("attention", attention_forward, attention_params, "G", attention_G, "y"),
    ("mixer", mixer_forward, mixer_params, "g", mixer_g, "q_tot"),
]

out = {}
for case, fwd, params, gname, G, outname in CASES:
    loss = (lambda f, G: lambda p: np.sum(f(p) * G))(fwd, G)
    grads = grad(loss)(params)
    worst = check_fd(loss, params, grads)
    print(f"{case}: loss={loss(params):.12f}  finite-difference check OK (worst rel err {worst:.2e})")
    for name, val in params.items():
        put(out, f"{case}.{name}", val)
    put(out, f"{case}.{gname}", G)
    put(out, f"{case}.{outname}", fwd(params))
    for name in params:
        put(out, f"{case}.grad.{name}", grads[name])

path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "reference.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1)
print("wrote", path, f"({len(out) // 2} arrays)")

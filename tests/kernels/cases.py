"""Shared network configurations and random problem instances for the kernel tests."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# (kind, n, network_layout keywords): several shapes, widths different from n included.
NETWORK_CASES = [
    ("resnet", 3, dict(blocks=2, hidden_layers=1, width=3)),
    ("resnet", 4, dict(blocks=3, hidden_layers=2, width=5)),
    ("resnet", 2, dict(blocks=1, hidden_layers=3, width=1)),
    ("resnet", 5, dict(blocks=2, hidden_layers=1)),  # default width = n
    ("fully-connected", 3, dict(blocks=3, hidden_layers=1, width=4)),
    ("fully-connected", 5, dict(blocks=2, hidden_layers=2, width=2)),
    ("fully-connected", 2, dict(blocks=1, hidden_layers=1, width=6)),
    ("shallow", 3, dict(width=7)),
    ("shallow", 4, dict(width=1)),
    ("identity", 3, {}),
    ("none", 4, {}),
]


def case_id(case) -> str:
    kind, n, kw = case
    return f"{kind}-n{n}-" + "-".join(f"{k}{v}" for k, v in kw.items())


class Problem(NamedTuple):
    """A random plant / reference instance drawn like the paper's section "Simulations"."""

    A: np.ndarray       # (n, 6n) ~ U(0, 0.1)
    x0: np.ndarray      # (n,)   ~ U(0, 2)
    omega: np.ndarray   # (n,)   ~ U(0, 20)


def make_problem(n: int, seed: int) -> Problem:
    rng = np.random.default_rng(seed)
    return Problem(rng.uniform(0.0, 0.1, (n, 6 * n)), rng.uniform(0.0, 2.0, n),
                   rng.uniform(0.0, 20.0, n))


def random_theta(n_weights: int, seed: int, scale: float = 0.5, rows: int | None = None):
    """Weights ~ U(-scale, scale); ``rows`` gives a (rows, P) Monte Carlo batch."""
    rng = np.random.default_rng(seed)
    shape = (n_weights,) if rows is None else (rows, n_weights)
    return rng.uniform(-scale, scale, shape)


FD_STEP = 1e-6


def fd_jacobian(fun, theta: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """Central finite-difference Jacobian of ``fun`` (R^P -> R^n), shape (n, P)."""
    cols = []
    for k in range(theta.size):
        tp, tm = theta.copy(), theta.copy()
        tp[k] += step
        tm[k] -= step
        cols.append((fun(tp) - fun(tm)) / (2 * step))
    n = fun(theta).size
    return np.stack(cols, axis=1) if cols else np.zeros((n, 0))


def fd_tolerance(reference: np.ndarray, rel: float = 1e-7) -> float:
    """Absolute tolerance for a finite-difference comparison: ``rel`` times the scale."""
    return rel * max(1.0, float(np.abs(reference).max(initial=0.0)))

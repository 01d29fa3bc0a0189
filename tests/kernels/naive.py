"""Slow, obviously-correct reference transcription of the paper's equations.

Everything here is plain numpy, written from the paper ("Lyapunov-Based Deep ResNet
Adaptive Control", ``shared/paper/resnet-adaptive-control.tex``) and the binding contract
``docs/kernel-api.md`` -- never from the Numba kernels in ``resnet_mc.kernels``. It is the
reference the kernel tests compare against; speed is irrelevant, clarity is the point.

Conventions
-----------
* A network is described by a list of blocks, each block a list of weight-matrix shapes
  ``(fan_in, fan_out)``: ``V_{p,j}`` is ``L_{p,j} x L_{p,j+1}`` and the block maps
  ``eta_p -> Phi_p = V_{p,k_p}^T phi(V_{p,k_p-1}^T ... phi(V_{p,0}^T eta_p))`` (the paper's
  ``Phi_p`` with ``phi = tanh``, no biases; or another smooth ``phi``, :data:`ACTIVATIONS`).
* ``theta`` stacks the matrices in network order; each matrix is stored row by row (C order):
  ``theta[offset + a*fan_out + b] == V[a, b]`` (contract, "Layout of a network").
* The paper's ``vec`` is defined row by row, but its Kronecker identity
  (eq:vec_prop / eq:vec_diff_prop) -- and hence ``I (x) phi^T`` in eq:Lambda_p0 /
  eq:Lambda_pj -- holds for the *column-stacked* vec. :func:`phi_prime` therefore builds
  each ``Lambda_{p,j}`` with the paper's Kronecker formula (columns ordered like the
  column-stacked ``vec(V)``: entry ``V[a, b]`` at column ``b*fan_in + a``) and then permutes
  the columns into the C-order layout of ``theta``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

KINDS = ("resnet", "fully-connected", "shallow", "identity", "none")


def _sigmoid(z):
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-z))


#: Each activation phi and its derivative phi'(z), straight from their definitions.
ACTIVATIONS = {
    "tanh": (np.tanh, lambda z: 1.0 - np.tanh(z) ** 2),
    "sigmoid": (_sigmoid, lambda z: _sigmoid(z) * (1.0 - _sigmoid(z))),
    "swish": (lambda z: z * _sigmoid(z),
              lambda z: _sigmoid(z) + z * _sigmoid(z) * (1.0 - _sigmoid(z))),
    "softplus": (lambda z: np.logaddexp(0.0, z), _sigmoid),
}

# Divergence rule of the contract ("Closed loop"): a run stops after a step that leaves any
# of x or theta non-finite, or ||x|| > 1e6, or ||theta|| > 1e6.
DIVERGENCE_BOUND = 1e6


# ---------------------------------------------------------------------------------------
# Network description
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NaiveNet:
    """Independent description of a network of the paper.

    Attributes
    ----------
    kind : str
        ``"resnet" | "fully-connected" | "shallow" | "identity" | "none"``.
    n : int
        Input = output width (``L_{p,0} = L_{p,k_p+1} = n``, constraint under
        eq:eta_p_recursion).
    blocks : list of list of (int, int)
        ``blocks[p][j] == (L_{p,j}, L_{p,j+1})``, the shape of ``V_{p,j}``.
    shortcut : bool
        True for the ResNet (eq:ResNet1_arch) and for ``identity`` (no blocks: Phi(x) = x);
        False for a plain composition of blocks.
    activation : str
        ``phi`` of the hidden layers, a key of :data:`ACTIVATIONS`.
    """

    kind: str
    n: int
    blocks: list = field(default_factory=list)
    shortcut: bool = False
    activation: str = "tanh"

    @property
    def shapes(self) -> list[tuple[int, int]]:
        """Matrix shapes in network order (the order of ``theta``)."""
        return [s for blk in self.blocks for s in blk]

    @property
    def n_weights(self) -> int:
        """``P = sum_p sum_j L_{p,j} L_{p,j+1}``."""
        return int(sum(a * b for a, b in self.shapes))

    @property
    def offsets(self) -> list[int]:
        """Start of every matrix in ``theta`` plus the total, ``len == M + 1``."""
        out = [0]
        for a, b in self.shapes:
            out.append(out[-1] + a * b)
        return out


def describe(kind: str, n: int, *, blocks: int = 1, hidden_layers: int = 1,
             width: int | None = None, activation: str = "tanh") -> NaiveNet:
    """Build a :class:`NaiveNet` from the contract's ``network_layout`` arguments.

    resnet / fully-connected: ``blocks`` blocks, each ``hidden_layers`` hidden layers of
    ``width`` neurons (matrices ``n x w, w x w, ..., w x n``). shallow: ``V_0`` (``n x H``),
    ``V_1`` (``H x n``), the paper's ``V_1^T phi(V_0^T x)``. identity: no weights,
    ``Phi(x) == x``; none: no weights, ``Phi == 0``.
    """
    w = n if width is None else width
    if kind in ("resnet", "fully-connected"):
        blk = [(n, w)] + [(w, w)] * (hidden_layers - 1) + [(w, n)]
        return NaiveNet(kind, n, [list(blk) for _ in range(blocks)], kind == "resnet",
                        activation)
    if kind == "shallow":
        return NaiveNet(kind, n, [[(n, w), (w, n)]], False, activation)
    if kind == "identity":
        return NaiveNet(kind, n, [], True)
    if kind == "none":
        return NaiveNet(kind, n, [], False)
    raise ValueError(f"unknown kind {kind!r}")


def from_layout(layout) -> NaiveNet:
    """Rebuild a :class:`NaiveNet` from the contract's ``NetworkLayout`` fields.

    Uses only ``kind, n, fan_in, fan_out, block_start, shortcut, activation``; the offsets
    are recomputed independently (and compared with ``layout.offset`` by the tests).
    """
    fan_in = [int(v) for v in layout.fan_in]
    fan_out = [int(v) for v in layout.fan_out]
    bs = [int(v) for v in layout.block_start]
    blocks = [[(fan_in[i], fan_out[i]) for i in range(bs[p], bs[p + 1])]
              for p in range(len(bs) - 1)]
    blocks = [b for b in blocks if b]
    return NaiveNet(str(layout.kind), int(layout.n), blocks, bool(layout.shortcut),
                    str(layout.activation))


def unpack(net: NaiveNet, theta: np.ndarray) -> list[list[np.ndarray]]:
    """Split ``theta`` into the weight matrices ``V_{p,j}`` (C order, row by row)."""
    theta = np.asarray(theta, dtype=float)
    assert theta.shape == (net.n_weights,), (theta.shape, net.n_weights)
    mats, pos = [], 0
    for blk in net.blocks:
        row = []
        for a, b in blk:
            row.append(theta[pos:pos + a * b].reshape(a, b))  # V[a_, b_] = theta[pos + a_*b + b_]
            pos += a * b
        mats.append(row)
    return mats


# ---------------------------------------------------------------------------------------
# Forward pass, eq:varphi_pj, eq:eta_p_recursion, eq:ResNet1_arch
# ---------------------------------------------------------------------------------------
def block_hidden(V: list[np.ndarray], eta: np.ndarray,
                 activation: str = "tanh") -> list[np.ndarray]:
    """``[varphi_{p,0}, ..., varphi_{p,k_p}]`` of one block (eq:varphi_pj), phi = tanh (or
    ``activation``)."""
    phi = ACTIVATIONS[activation][0]
    varphi = [np.asarray(eta, dtype=float)]
    for j in range(1, len(V)):
        varphi.append(phi(V[j - 1].T @ varphi[j - 1]))
    return varphi


def block_output(V: list[np.ndarray], eta: np.ndarray, activation: str = "tanh") -> np.ndarray:
    """``Phi_p^{theta_p}(eta_p) = V_{p,k_p}^T varphi_{p,k_p}``."""
    return V[-1].T @ block_hidden(V, eta, activation)[-1]


def block_inputs(net: NaiveNet, x: np.ndarray, theta: np.ndarray) -> list[np.ndarray]:
    """``[eta_1, ..., eta_m]`` (eq:eta_hat_p_recursion; without shortcut eta_{p+1} = Phi_p)."""
    mats = unpack(net, theta)
    etas = [np.asarray(x, dtype=float)]
    for V in mats[:-1]:
        out = block_output(V, etas[-1], net.activation)
        etas.append(etas[-1] + out if net.shortcut else out)
    return etas


def forward(net: NaiveNet, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Network output ``Phi^theta(x)`` (eq:ResNet1_arch; fully-connected/shallow: no shortcut).

    The ``"identity"`` architecture returns x, ``"none"`` zeros.
    """
    x = np.asarray(x, dtype=float)
    if not net.blocks:
        return x.copy() if net.shortcut else np.zeros(net.n)
    mats = unpack(net, theta)
    eta_m = block_inputs(net, x, theta)[-1]
    out = block_output(mats[-1], eta_m, net.activation)
    return eta_m + out if net.shortcut else out


# ---------------------------------------------------------------------------------------
# Jacobian Phi' = dPhi/dtheta, eq:Phi_prime .. eq:Phi_pj
# ---------------------------------------------------------------------------------------
def colstack_to_c_order(fan_in: int, fan_out: int) -> np.ndarray:
    """Column permutation from column-stacked ``vec(V)`` to the C-order layout of ``theta``.

    ``perm[a*fan_out + b] == b*fan_in + a``, so ``Lambda_c = Lambda_kron[:, perm]`` where
    ``Lambda_kron`` is the paper's Kronecker formula, whose column ``b*fan_in + a`` is the
    derivative w.r.t. ``V[a, b]``.
    """
    return np.arange(fan_in * fan_out).reshape(fan_out, fan_in).T.ravel()


def _activation_jacobians(V: list[np.ndarray], varphi: list[np.ndarray],
                          activation: str = "tanh") -> list[np.ndarray]:
    """``varphi'_{p,l} = diag(phi'(V_{p,l-1}^T varphi_{p,l-1}))`` (tanh: ``1 - tanh^2``),
    l = 1..k_p.

    Index 0 of the returned list is a placeholder (None) so indices match the paper's ``l``.
    """
    dphi = ACTIVATIONS[activation][1]
    return [None] + [np.diag(dphi(V[l - 1].T @ varphi[l - 1])) for l in range(1, len(V))]


def _chain(V, dphi, start: int, size: int) -> np.ndarray:
    """Right-to-left product ``prod_{l=start}^{k_p} V_{p,l}^T varphi'_{p,l}`` (I if empty)."""
    prod = np.eye(size)
    for l in range(start, len(V)):  # l = start .. k_p, each new factor multiplies on the left
        prod = V[l].T @ dphi[l] @ prod
    return prod


def block_lambda_kron(V: list[np.ndarray], eta: np.ndarray,
                      activation: str = "tanh") -> list[np.ndarray]:
    """``[Lambda_{p,0}, ..., Lambda_{p,k_p}]`` exactly as eq:Lambda_p0 / eq:Lambda_pj.

    Columns are in the column-stacked vec order of each ``V_{p,j}`` (see module docstring).
    """
    varphi = block_hidden(V, eta, activation)
    dphi = _activation_jacobians(V, varphi, activation)
    out = []
    for j in range(len(V)):
        L_next = V[j].shape[1]  # L_{p,j+1}
        chain = _chain(V, dphi, j + 1, L_next)
        out.append(chain @ np.kron(np.eye(L_next), varphi[j].reshape(1, -1)))
    return out


def block_xi(V: list[np.ndarray], eta: np.ndarray, activation: str = "tanh") -> np.ndarray:
    """``Xi_p = dPhi_p/deta_p`` (eq:Phi_pj)."""
    varphi = block_hidden(V, eta, activation)
    dphi = _activation_jacobians(V, varphi, activation)
    return _chain(V, dphi, 1, V[0].shape[1]) @ V[0].T


def _phi_prime_blocks(net: NaiveNet, x, theta) -> list[list[np.ndarray]]:
    """Per matrix ``dPhi/dvec(V_{p,j})`` in column-stacked vec order (paper's Kronecker)."""
    mats = unpack(net, theta)
    etas = block_inputs(net, x, theta)
    m = len(mats)
    xis = [block_xi(mats[p], etas[p], net.activation) for p in range(m)]
    out = []
    for p in range(m):
        # eq:Phi_p_prime: (prod_{l=p+1}^m (I + Xi_l)) Lambda_p; without shortcuts
        # (Remark rem:vanishing gradient) the factors are Xi_l.
        left = np.eye(net.n)
        for l in range(p + 1, m):
            left = ((np.eye(net.n) + xis[l]) if net.shortcut else xis[l]) @ left
        out.append([left @ lam for lam in block_lambda_kron(mats[p], etas[p], net.activation)])
    return out


def phi_prime(net: NaiveNet, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Full Jacobian ``Phi' = dPhi/dtheta`` (n, P) in the C-order layout of ``theta``.

    Built from eq:Phi_prime (``[Phi'_1 ... Phi'_m]``), eq:Phi_p_prime, eq:Lambda_p,
    eq:Lambda_p0, eq:Lambda_pj and eq:Phi_pj with ``np.kron``; each ``Lambda_{p,j}``
    is then column-permuted from column-stacked vec order to C order
    (:func:`colstack_to_c_order`).
    """
    cols = [np.zeros((net.n, 0))]
    for blk_shapes, blk in zip(net.blocks, _phi_prime_blocks(net, x, theta), strict=True):
        for (a, b), lam in zip(blk_shapes, blk, strict=True):
            cols.append(lam[:, colstack_to_c_order(a, b)])
    return np.concatenate(cols, axis=1)


def phi_prime_t_e(net: NaiveNet, x, theta, e, gradient_layout: str = "consistent"):
    """``Phi'^T e`` (the adaptation-law direction of eq:adaptation_law), shape (P,).

    ``"consistent"``: the true gradient ``d(e^T Phi)/dtheta`` in the C-order layout.
    ``"authors-code"``: every matrix block ``G`` (fan_in x fan_out, C order) replaced by
    ``G.T`` flattened in C order (:func:`to_authors_code`).
    """
    g = phi_prime(net, x, theta).T @ np.asarray(e, dtype=float)
    if gradient_layout == "consistent":
        return g
    if gradient_layout == "authors-code":
        return to_authors_code(net, g)
    raise ValueError(f"unknown gradient_layout {gradient_layout!r}")


def to_authors_code(net: NaiveNet, g: np.ndarray) -> np.ndarray:
    """Authors'-code wiring: each block ``G = g[off:off+a*b].reshape(a, b)`` -> ``G.T.ravel()``.

    Note ``G.T.ravel()`` is the column-stacked ``vec(G)``, i.e. the raw column order of the
    paper's Kronecker formula stored without the permutation into C order.
    """
    out = np.empty_like(g)
    off = net.offsets
    for i, (a, b) in enumerate(net.shapes):
        out[off[i]:off[i + 1]] = g[off[i]:off[i + 1]].reshape(a, b).T.ravel()
    return out


def phi_prime_t_e_authors_kron(net: NaiveNet, x, theta, e) -> np.ndarray:
    """Authors'-code ``Phi'^T e`` directly from the unpermuted Kronecker formula.

    A second, independent route to ``phi_prime_t_e(..., "authors-code")``.
    """
    e = np.asarray(e, dtype=float)
    parts = [np.zeros(0)]
    for blk in _phi_prime_blocks(net, x, theta):
        parts.extend(lam.T @ e for lam in blk)
    return np.concatenate(parts)


# ---------------------------------------------------------------------------------------
# Plant, section "Simulations"
# ---------------------------------------------------------------------------------------
def regressor(x: np.ndarray) -> np.ndarray:
    """``y(x) = [x, tanh x, sin x, sech x, x.x, x.x.x]`` (6n,)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(over="ignore"):
        sech = 1.0 / np.cosh(x)
    return np.concatenate([x, np.tanh(x), np.sin(x), sech, x * x, x * x * x])


def plant_drift(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``f(x) = A y(x)`` with ``A`` (n, 6n)."""
    return np.asarray(A, dtype=float) @ regressor(x)


def lorenz(x: np.ndarray, sigma: float = 10.0, rho: float = 28.0,
           beta: float = 8.0 / 3.0) -> np.ndarray:
    """The Lorenz system (Lorenz 1963, eqs. 25-27): ``x' = sigma (y - x)``,
    ``y' = rho x - y - x z``, ``z' = x y - beta z`` (the paper's sigma = 10, r = 28, b = 8/3)."""
    return np.array([sigma * (x[1] - x[0]), rho * x[0] - x[1] - x[0] * x[2],
                     x[0] * x[1] - beta * x[2]])


def van_der_pol(x: np.ndarray, mu: float = 1.0) -> np.ndarray:
    """The van der Pol oscillator (van der Pol 1926) as a first-order system:
    ``x1' = x2``, ``x2' = mu (1 - x1^2) x2 - x1``."""
    return np.array([x[1], mu * (1.0 - x[0] ** 2) * x[1] - x[0]])


# ---------------------------------------------------------------------------------------
# Closed loop: eq:u, eq:adaptation_law (+ e-mod / sigma-mod), Euler, contract metrics
# ---------------------------------------------------------------------------------------
class NaiveMetrics(NamedTuple):
    """The contract's ``RunMetrics`` for one run (scalars)."""

    cost: float
    e_rms: float
    f_tilde_rms: float
    u_rms: float
    e_final: float
    e_tail_max: float
    t_end: float
    steps: int
    diverged: bool


class NaiveTrace(NamedTuple):
    """Every step ``i = 0 .. steps-1`` of one run (values before that step's update)."""

    t: np.ndarray           # (steps,)
    e: np.ndarray           # (steps, n)
    x: np.ndarray           # (steps, n)
    x_d: np.ndarray         # (steps, n)
    u: np.ndarray           # (steps, n)
    f_tilde: np.ndarray     # (steps, n)
    theta: np.ndarray       # (steps, P)


def _takes_time(function) -> bool:
    """A drift ``f(x, t)`` (a time-varying plant) rather than ``f(x)``."""
    import inspect

    return len(inspect.signature(function).parameters) == 2


def reference_trajectory(omega: np.ndarray, t: float):
    """``x_d = 0.5 + sin(omega t)``, ``xd_dot = omega cos(omega t)``."""
    omega = np.asarray(omega, dtype=float)
    return 0.5 + np.sin(omega * t), omega * np.cos(omega * t)


def simulate(net: NaiveNet, A, x0, omega, theta0, *, dt: float, n_steps: int,
             sigma_e: float, sigma_s: float, gamma: float, adaptation: str = "gradient",
             sigma_theta: float = 0.0, gradient_layout: str = "consistent",
             q: float = 1.0, r: float = 0.01, record: bool = False, drift=None,
             reference=None, disturbance=None, noise=None, robust: str = "sgn",
             robust_width: float = 0.0, theta_bar: float = 0.0, input_gain=None):
    """One Euler closed-loop run, exactly as the contract's "Closed loop" section.

    Step ``i`` (``t_i = i dt``): ``e = x - x_d``; ``u = xd_dot - Phi - sigma_e e
    - sigma_s sgn(e)`` (eq:u, ``sgn(0) = 0``); ``f~ = f(x) - Phi``;
    ``theta_dot = gamma Phi'^T e`` (eq:adaptation_law with ``Gamma = gamma I``, ``Phi'`` from
    :func:`phi_prime`) minus ``sigma_theta ||e|| theta`` (e-mod) or ``sigma_theta theta``
    (sigma-mod); then ``x += dt (f + u)``; ``theta += dt theta_dot``.

    Metrics over ``i = 0 .. N-1``: ``J = sum (q e.e + r u.u) dt`` (left Riemann sum of the
    paper's cost), RMS of ``||e||``, ``||f~||``, ``||u||``; ``e_final = ||x_N - x_d(N dt)||``;
    ``e_tail_max = max ||e_i||`` over ``2 i >= N``. Divergence (after a step: non-finite x or
    theta, ``||x|| > 1e6`` or ``||theta|| > 1e6``) stops the run with every metric ``+inf``
    except ``steps`` (including the diverging step) and ``t_end = steps dt``.

    A scenario (docs/scenarios.md) replaces parts of it: ``drift(x)`` (or ``drift(x, t)``,
    a time-varying plant, called at t_i) is f(x) in place of
    ``A y(x)``; ``reference(t)`` gives ``(x_d, xd_dot)`` in place of the sinusoid of omega;
    ``disturbance`` (n_steps, n) is added, ``x += dt (f + u + d_i)``; with ``noise``
    (n_steps, n) the controller sees ``x_hat = x + v_i`` and ``e_hat = x_hat - x_d``:
    ``u = xd_dot - Phi(x_hat) - sigma_e e_hat - sigma_s sgn(e_hat)``,
    ``theta_dot = gamma Phi'(x_hat)^T e_hat`` (``||e_hat||`` in the e-modification), while the
    metrics are those of the true ``e = x - x_d`` and ``f~ = f(x) - Phi(x_hat)``.

    Beyond the paper (issue 28): ``robust`` replaces ``sgn(e_hat)`` by ``clip(e_hat / eps,
    -1, 1)`` ("sat") or ``tanh(e_hat / eps)`` ("tanh"), ``eps = robust_width``;
    ``adaptation = "projection"`` (the authors' proj.m): ``Lambda = gamma Phi'^T e_hat``,
    ``theta_dot = Lambda`` if ``||theta||^2 < theta_bar^2`` or ``theta . Lambda <= 0``, else
    ``Lambda - theta (theta . Lambda) / ||theta||^2``; ``input_gain(x, t)`` (n, n): the
    control law gives ``v``, the plant gets ``u = solve(g(x_hat, t), v)`` and steps
    ``x += dt (f + g(x, t) u + d)``, J and the RMS of u are of u.

    Returns
    -------
    NaiveMetrics, or (NaiveMetrics, NaiveTrace) when ``record``.
    """
    if adaptation not in ("gradient", "e-mod", "sigma-mod", "projection"):
        raise ValueError(f"unknown adaptation {adaptation!r}")
    x = np.array(x0, dtype=float)
    theta = np.array(theta0, dtype=float)
    if drift is None:
        A = np.asarray(A, dtype=float)
        drift = lambda state: plant_drift(A, state)  # noqa: E731
    if reference is None:
        reference = lambda time: reference_trajectory(omega, time)  # noqa: E731
    cost = e2 = f2 = u2 = 0.0
    tail_max = 0.0
    rec = {k: [] for k in NaiveTrace._fields}
    steps, diverged = 0, False
    with np.errstate(all="ignore"):
        for i in range(n_steps):
            t = i * dt
            x_d, xd_dot = (np.asarray(v, dtype=float) for v in reference(t))
            e = x - x_d
            x_hat = x if noise is None else x + noise[i]
            e_hat = x_hat - x_d
            phi = forward(net, x_hat, theta)
            rho = {"sgn": np.sign, "sat": lambda z: np.clip(z / robust_width, -1.0, 1.0),
                   "tanh": lambda z: np.tanh(z / robust_width)}[robust](e_hat)
            v = xd_dot - phi - sigma_e * e_hat - sigma_s * rho
            u = v if input_gain is None else np.linalg.solve(input_gain(x_hat, t), v)
            f = np.asarray(drift(x, t) if _takes_time(drift) else drift(x), dtype=float)
            f_tilde = f - phi
            theta_dot = gamma * phi_prime_t_e(net, x_hat, theta, e_hat, gradient_layout)
            if adaptation == "projection" and not (theta @ theta < theta_bar ** 2
                                                   or theta @ theta_dot <= 0.0):
                theta_dot = theta_dot - theta * ((theta @ theta_dot) / (theta @ theta))
            if adaptation == "e-mod":
                theta_dot = theta_dot - sigma_theta * np.linalg.norm(e_hat) * theta
            elif adaptation == "sigma-mod":
                theta_dot = theta_dot - sigma_theta * theta
            if record:
                for k, v in (("t", t), ("e", e), ("x", x.copy()), ("x_d", x_d), ("u", u),
                             ("f_tilde", f_tilde), ("theta", theta.copy())):
                    rec[k].append(v)
            ee = float(e @ e)
            cost += (q * ee + r * float(u @ u)) * dt
            e2 += ee
            f2 += float(f_tilde @ f_tilde)
            u2 += float(u @ u)
            if 2 * i >= n_steps:
                tail_max = max(tail_max, float(np.sqrt(ee)))
            gu = u if input_gain is None else input_gain(x, t) @ u
            x = x + dt * (f + gu) if disturbance is None else x + dt * (f + gu + disturbance[i])
            theta = theta + dt * theta_dot
            steps = i + 1
            if (not np.all(np.isfinite(x)) or not np.all(np.isfinite(theta))
                    or np.linalg.norm(x) > DIVERGENCE_BOUND
                    or np.linalg.norm(theta) > DIVERGENCE_BOUND):
                diverged = True
                break
    if diverged:
        inf = float("inf")
        metrics = NaiveMetrics(inf, inf, inf, inf, inf, inf, steps * dt, steps, True)
    else:
        x_d_end = np.asarray(reference(n_steps * dt)[0], dtype=float)
        N = n_steps
        metrics = NaiveMetrics(cost, np.sqrt(e2 / N), np.sqrt(f2 / N), np.sqrt(u2 / N),
                               float(np.linalg.norm(x - x_d_end)), tail_max, N * dt, N, False)
    if not record:
        return metrics
    n, P = net.n, net.n_weights
    shapes = {"t": (0,), "theta": (0, P)}
    trace = NaiveTrace(**{k: (np.array(v, dtype=float) if v else np.zeros(shapes.get(k, (0, n))))
                          for k, v in rec.items()})
    return metrics, trace

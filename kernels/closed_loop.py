"""The Euler-integrated closed loop: control law, adaptation law, cost and RMS metrics.

One step at t_i = i·dt (section Simulations of the paper):

- reference x_d = 0.5 + sin(ω t_i), ẋ_d = ω cos(ω t_i); tracking error e = x − x_d (eq: e);
- control u = ẋ_d − Φ(x; θ̂) − σ_e e − σ_s sgn(e) (eq:u), sgn(0) = 0;
- adaptation θ̂̇ = γ Φ′ᵀe (eq:adaptation_law), with the e-modification −σ_θ‖e‖θ̂ or the
  σ-modification −σ_θ θ̂ added (Remark rem:sigma mod);
- x ← x + dt (f(x) + u) (eq: xDot), θ̂ ← θ̂ + dt θ̂̇.

Metrics (left Riemann sums over i = 0 … N−1, the same sums the Euler steps use):
J = Σ (q eᵢᵀeᵢ + r uᵢᵀuᵢ) dt; ‖e_rms‖ = sqrt(mean ‖eᵢ‖²), likewise ‖f̃_rms‖ with
f̃ = f(x) − Φ(x; θ̂) and ‖u_rms‖; ‖e(T)‖ from the final state; e_tail_max = max ‖eᵢ‖ over
2i ≥ N (the paper's ultimate bound); t_end = steps·dt.

Divergence: after a step, if x or θ̂ holds a non-finite value, or ‖x‖ > 1e6 or ‖θ̂‖ > 1e6,
the run stops with ``diverged`` set, ``steps`` the number of steps taken (that one included)
and every other metric +inf. Kernels never raise on it.

A user's plant that fails at step i, its x finite (x diverges first otherwise), stops the
run there with ``plant_fault`` set and ``diverged`` not: :data:`PLANT_NONFINITE` where f(x)
holds NaN or ±inf, :data:`PLANT_RAISED` where the function raised; ``steps = i`` (the steps
completed before it), ``t_end = i·dt`` (the t the plant was called at), every other metric
+inf, and the x it was called with in the scenario's last array (for the message of
:func:`~resnet_mc.kernels.simulate.simulate`). The paper's plant A·y(x) is finite for
every finite x below the escape threshold, and is not checked.

Beyond the paper (per-run kernel only, :func:`~resnet_mc.kernels.simulate.batched_holds`):

- robust term: σ_s ρ(e) in place of the sliding-mode term σ_s sgn(e) of eq:u, ρ(e) =
  clip(e/ε, −1, 1) (``sat``) or tanh(e/ε) (``tanh``), elementwise, ε = ``robust_width``: a
  boundary layer against sgn's chattering (sgn is the limit ε → 0; the paper's Remark
  rem:sigma mod drops the term instead);
- projection (``adaptation`` 3, the authors' ``proj.m``): Λ = γ Φ′ᵀe (eq:adaptation_law),
  θ̂̇ = Λ if ‖θ̂‖² < θ̄² or θ̂ᵀΛ ≤ 0, else Λ − θ̂ (θ̂ᵀΛ / ‖θ̂‖²); θ̂ ← θ̂ + dt θ̂̇ (θ̄ plays
  the part of the paper's bound θ̄ on the ideal weights, Remark rem:sigma mod);
- input gain: ẋ = f(x, t) + g(x, t) u + d (eq: xDot with a known invertible g); the
  paper's control law (eq:u) gives v, and u = g(x̂, t)⁻¹ v
  (:func:`~resnet_mc.kernels.controller.solve_gain`, Gaussian elimination with partial
  pivoting, no inverse formed); the plant steps with g at its true x,
  x ← x + dt (f + g u + d); J and ‖u_rms‖ are of u. A g that is singular (a pivot at most
  n·ε_mach·max|g_ij|) or not finite stops the run as a plant failure does, code
  :data:`GAIN_SINGULAR`.

A :class:`~resnet_mc.kernels.scenario.Scenario` may replace the plant, the reference, add a
disturbance d (x ← x + dt (f(x) + u + d)) and measurement noise (see that module). The
kernel is built per :class:`~resnet_mc.kernels.scenario.Variant` (:func:`per_run_kernel_for`:
the activation); the plant, its input gain, the reference, the disturbance, the noise, the
robust term and the law are run-time data. A user's plant arrives as an argument, its C
callback (:mod:`~resnet_mc.kernels.user_plant`), so that this kernel too is cached by Numba
across processes.
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels._jit import jit
from resnet_mc.kernels.controller import project, robust_term, solve_gain
from resnet_mc.kernels.network import forward_kernel, max_width, reverse_kernel
from resnet_mc.kernels.plant import drift_kernel
from resnet_mc.kernels.scenario import (
    NO_DISTURBANCE,
    PAPER,
    RUN_DISTURBANCE,
    SHARED_DISTURBANCE,
    Variant,
)
from resnet_mc.kernels.vocabulary import GAIN_SINGULAR

#: Column order of the metrics array every closed-loop kernel writes.
METRIC_FIELDS: tuple[str, ...] = (
    "cost", "e_rms", "f_tilde_rms", "u_rms", "e_final", "e_tail_max", "t_end", "steps",
    "diverged", "plant_fault",
)
N_METRICS = len(METRIC_FIELDS)

#: A run whose ‖x‖ or ‖θ̂‖ exceeds this has escaped (divergence threshold).
ESCAPE_NORM = 1e6

#: ``plant_fault`` codes: a user's plant returned a non-finite f(x) while x was finite, or
#: its function raised (the C callback returns non-zero), or its input gain g(x, t) was
#: singular or not finite.
PLANT_NONFINITE, PLANT_RAISED = 1, 2
#: The adaptation code of the projection law (ADAPTATION_LAWS.index("projection")).
PROJECTION = 3


@jit
def disturbance_kind(d_shared, d_runs):
    """Which disturbance a scenario's arrays hold (:func:`~.scenario.scenario_arrays`):
    :data:`~.scenario.SHARED_DISTURBANCE` (a (N, n) table), :data:`~.scenario.RUN_DISTURBANCE`
    (one per run) or :data:`~.scenario.NO_DISTURBANCE` (both empty)."""
    if d_shared.shape[0] > 0:
        return SHARED_DISTURBANCE
    if d_runs.shape[0] > 0:
        return RUN_DISTURBANCE
    return NO_DISTURBANCE


@jit
def write_diverged(metrics, row, steps, dt):
    """Fill ``metrics[row]`` for a run that escaped after ``steps`` steps."""
    for c in range(6):
        metrics[row, c] = np.inf
    metrics[row, 6] = steps * dt
    metrics[row, 7] = steps
    metrics[row, 8] = 1.0
    metrics[row, 9] = 0.0


@jit
def write_plant_fault(metrics, row, steps, dt, fault):
    """Fill ``metrics[row]`` for a run whose plant failed (``fault``) at t = steps·dt."""
    for c in range(6):
        metrics[row, c] = np.inf
    metrics[row, 6] = steps * dt
    metrics[row, 7] = steps
    metrics[row, 8] = 0.0
    metrics[row, 9] = fault


@jit
def plant_fault(status, f):
    """The ``plant_fault`` code of one call of a user's plant: its C callback's ``status``
    (non-zero: it raised, f not written), else whether f holds a non-finite value."""
    if status != 0:
        return PLANT_RAISED
    for j in range(f.shape[0]):
        if not math.isfinite(f[j]):
            return PLANT_NONFINITE
    return 0


@jit
def gain_at(gain, x, n, t, params, g, lu, v, u):
    """g = g(x, t) (n·n) through its C callback; u = g⁻¹ v with ``lu`` (n·n) as scratch.
    Returns the ``plant_fault`` code (0: u written)."""
    if gain(x.ctypes, n, t, params.ctypes, params.shape[0], g.ctypes) != 0:
        return PLANT_RAISED
    for k in range(n * n):
        lu[k] = g[k]
    for j in range(n):
        u[j] = v[j]
    return solve_gain(lu, u, n)


@jit
def write_finished(metrics, row, n_steps, dt, q_ee_r_uu, ee, ff, uu, e_final, tail):
    """Fill ``metrics[row]`` for a run that reached t_final."""
    metrics[row, 0] = q_ee_r_uu * dt
    metrics[row, 1] = math.sqrt(ee / n_steps)
    metrics[row, 2] = math.sqrt(ff / n_steps)
    metrics[row, 3] = math.sqrt(uu / n_steps)
    metrics[row, 4] = e_final
    metrics[row, 5] = tail
    metrics[row, 6] = n_steps * dt
    metrics[row, 7] = n_steps
    metrics[row, 8] = 0.0
    metrics[row, 9] = 0.0


_KERNELS: dict[tuple, object] = {}


def per_run_kernel_for(variant: Variant = PAPER):
    """The per-run closed-loop kernel of ``variant``.

    Built once per variant and process; its machine code is cached by Numba across
    processes. A user's plant and its input gain are run-time data, as the rest of a
    scenario.
    """
    key = (int(variant.activation),)
    if key not in _KERNELS:
        _KERNELS[key] = _make_per_run_kernel(*key)
    return _KERNELS[key]


def _make_per_run_kernel(activation: int):  # noqa: C901
    @jit
    def run_kernel(A, x0, omega, theta0, fan_in, fan_out, offset, block_start, shortcut,
                   act_offset, dt, n_steps, sigma_e, sigma_s, gamma, adaptation, sigma_theta,
                   gradient_layout, q, r, robust, robust_width, theta_bar, record_every,
                   weight_indices, rec_t, rec_norms, rec_e, rec_x, rec_xd, rec_w, rec_inputs,
                   metrics, scenario):
        """Every row of ``theta0`` (B, P), one run after the other, one step at a time.

        Writes run b's metrics into ``metrics[b]`` (columns :data:`METRIC_FIELDS`). With
        ``record_every = k > 0`` step i of each run is recorded when ``i % k == 0`` into
        ``rec_t[i // k]``, ``rec_norms[i // k] = (‖e‖, ‖f̃‖, ‖u‖)``, ``rec_e``, ``rec_x``,
        ``rec_xd`` (n each), ``rec_w = θ̂[weight_indices]`` and ``rec_inputs[i // k] =
        (u, v, d)`` (3 × n; v = u without an input gain, d = 0 without a disturbance)
        (meant for B = 1). Returns the number of samples recorded of the last run.
        ``adaptation``: 0 gradient, 1 e-mod, 2 σ-mod, 3 projection onto ‖θ̂‖ ≤ ``theta_bar``;
        ``robust``: ρ of the control law, 0 sgn, 1 sat, 2 tanh, with ``robust_width`` ε of
        a boundary layer; ``gradient_layout``: 0 consistent, 1 authors-code; ``scenario``:
        the arrays of :func:`~resnet_mc.kernels.scenario.scenario_arrays` (each read where
        it is not empty), then the plant's C callback, a (B, n) array that receives the x of
        a run whose plant failed, the input gain's C callback and which of the two are the
        user's, ``[plant, gain]`` (:func:`~resnet_mc.kernels.simulate.kernel_scenario`).
        """
        params, xd_given, xd_dot_given = scenario[0], scenario[1], scenario[2]
        d_shared, d_runs, noise_runs = scenario[3], scenario[4], scenario[5]
        # a scenario's parts are run-time data, read where their arrays are not empty
        given_reference = xd_given.shape[0] > 0
        disturbance = disturbance_kind(d_shared, d_runs)
        noise = noise_runs.shape[0] > 0
        user_plant = scenario[9][0] != 0  # f = drift(x, t, params) through scenario[6]
        input_gain = scenario[9][1] != 0  # g(x, t) through scenario[8]
        n = x0.shape[0]
        n_weights = theta0.shape[1]
        width = max_width(fan_in, fan_out, n)
        layout_arrays = (fan_in, fan_out, offset, block_start, act_offset)
        layer_inputs = np.zeros(act_offset[act_offset.shape[0] - 1])
        layer_slopes = np.zeros(act_offset[act_offset.shape[0] - 1])
        block_out = np.zeros(n)
        phi = np.zeros(n)
        f = np.zeros(n)
        y = np.zeros(6 * n)
        e = np.zeros(n)
        u = np.zeros(n)
        v = np.zeros(n)  # the paper's control law; u = v without an input gain
        gu = np.zeros(n)  # g(x, t) u, the input as the plant receives it
        g_seen = np.zeros(n * n)  # g(x̂, t), the controller's
        g_true = np.zeros(n * n)  # g(x, t), the plant's (under measurement noise)
        g_lu = np.zeros(n * n)
        lam = np.zeros(n_weights)  # Λ = γ Φ′ᵀ ê of the projection law
        xd = np.zeros(n)
        xd_dot = np.zeros(n)
        x_seen = np.zeros(n)  # x̂ = x + v under measurement noise
        e_seen = np.zeros(n)  # ê = x̂ − x_d
        g_out = np.zeros(n)
        g_z = np.zeros(width)
        g_h = np.zeros(width)
        e_control = e_seen if noise else e  # what the controller sees: ê, or e
        g_plant = g_true if noise else g_seen  # the g the plant steps with: g(x, t)
        step = dt * gamma
        theta_bar_sq = theta_bar * theta_bar
        n_rec = 0
        for row in range(theta0.shape[0]):
            x = x0.copy()
            x_control = x_seen if noise else x  # x̂, or x
            theta = theta0[row].copy()
            cost = 0.0
            ee_sum = 0.0
            ff_sum = 0.0
            uu_sum = 0.0
            tail = 0.0
            n_rec = 0
            diverged = False
            for i in range(n_steps):
                t = i * dt
                if given_reference:
                    for j in range(n):
                        xd[j] = xd_given[i, j]
                        xd_dot[j] = xd_dot_given[i, j]
                else:
                    for j in range(n):
                        wt = omega[j] * t
                        xd[j] = 0.5 + math.sin(wt)
                        xd_dot[j] = omega[j] * math.cos(wt)
                ee = 0.0
                for j in range(n):
                    e[j] = x[j] - xd[j]
                    ee += e[j] * e[j]
                ee_seen = ee
                if noise:
                    ee_seen = 0.0
                    for j in range(n):
                        x_seen[j] = x[j] + noise_runs[row, i, j]
                        e_seen[j] = x_seen[j] - xd[j]
                        ee_seen += e_seen[j] * e_seen[j]
                forward_kernel(x_control, theta, layout_arrays, shortcut, activation,
                               layer_inputs, layer_slopes, block_out, phi)
                if user_plant:  # f = drift(x, t, params); a failure stops the run here
                    fault = plant_fault(scenario[6](x.ctypes, n, t, params.ctypes,
                                                    params.shape[0], f.ctypes), f)
                    if fault != 0:
                        write_plant_fault(metrics, row, i, dt, fault)
                        for j in range(n):
                            scenario[7][row, j] = x[j]
                        diverged = True  # stopped: no finished metrics
                        break
                else:
                    drift_kernel(A, x, y, f)
                uu = 0.0
                ff = 0.0
                if input_gain:
                    for j in range(n):
                        ej = e_control[j]
                        v[j] = xd_dot[j] - phi[j] - sigma_e * ej \
                            - sigma_s * robust_term(ej, robust, robust_width)
                        ft = f[j] - phi[j]
                        ff += ft * ft
                    # u = g(x̂, t)⁻¹ v; the plant receives g(x, t) u
                    fault = gain_at(scenario[8], x_control, n, t, params, g_seen, g_lu, v, u)
                    if fault == 0 and noise:
                        if scenario[8](x.ctypes, n, t, params.ctypes, params.shape[0],
                                       g_true.ctypes) != 0:
                            fault = PLANT_RAISED
                        else:
                            fault = plant_fault(0, g_true)
                            fault = GAIN_SINGULAR if fault != 0 else 0
                    if fault != 0:
                        write_plant_fault(metrics, row, i, dt, fault)
                        for j in range(n):
                            scenario[7][row, j] = x[j]
                        diverged = True
                        break
                    for j in range(n):
                        uu += u[j] * u[j]
                        acc = 0.0
                        for k in range(n):
                            acc += g_plant[j * n + k] * u[k]
                        gu[j] = acc
                else:
                    for j in range(n):
                        ej = e_control[j]
                        u[j] = xd_dot[j] - phi[j] - sigma_e * ej \
                            - sigma_s * robust_term(ej, robust, robust_width)
                        uu += u[j] * u[j]
                        ft = f[j] - phi[j]
                        ff += ft * ft
                cost += q * ee + r * uu
                ee_sum += ee
                ff_sum += ff
                uu_sum += uu
                if 2 * i >= n_steps:
                    tail = max(tail, math.sqrt(ee))
                if record_every > 0 and i % record_every == 0:
                    rec_t[n_rec] = t
                    rec_norms[n_rec, 0] = math.sqrt(ee)
                    rec_norms[n_rec, 1] = math.sqrt(ff)
                    rec_norms[n_rec, 2] = math.sqrt(uu)
                    for j in range(n):
                        rec_e[n_rec, j] = e[j]
                        rec_x[n_rec, j] = x[j]
                        rec_xd[n_rec, j] = xd[j]
                        rec_inputs[n_rec, 0, j] = u[j]
                        rec_inputs[n_rec, 1, j] = v[j] if input_gain else u[j]
                        if disturbance == SHARED_DISTURBANCE:
                            rec_inputs[n_rec, 2, j] = d_shared[i, j]
                        elif disturbance == RUN_DISTURBANCE:
                            rec_inputs[n_rec, 2, j] = d_runs[row, i, j]
                    for k in range(weight_indices.shape[0]):
                        rec_w[n_rec, k] = theta[weight_indices[k]]
                    n_rec += 1
                if adaptation == 1:
                    decay = 1.0 - dt * sigma_theta * math.sqrt(ee_seen)
                elif adaptation == 2:
                    decay = 1.0 - dt * sigma_theta
                else:
                    decay = 1.0
                if n_weights > 0 and adaptation == PROJECTION:  # Λ = γ Φ′ᵀê, then proj
                    reverse_kernel(e_control, theta, layout_arrays, shortcut, activation,
                                   layer_inputs, layer_slopes, gradient_layout, 0.0, gamma,
                                   g_out, g_z, g_h, lam)
                    project(theta, lam, theta_bar_sq, dt)
                elif n_weights > 0 and (step != 0.0 or adaptation != 0):  # γ = 0: θ̂ = θ̂(0)
                    reverse_kernel(e_control, theta, layout_arrays, shortcut, activation,
                                   layer_inputs, layer_slopes, gradient_layout, decay, step,
                                   g_out, g_z, g_h, theta)
                xx = 0.0
                for j in range(n):
                    uj = gu[j] if input_gain else u[j]
                    if disturbance == SHARED_DISTURBANCE:
                        x[j] += dt * (f[j] + uj + d_shared[i, j])
                    elif disturbance == RUN_DISTURBANCE:
                        x[j] += dt * (f[j] + uj + d_runs[row, i, j])
                    else:
                        x[j] += dt * (f[j] + uj)
                    xx += x[j] * x[j]
                tt = 0.0
                for k in range(n_weights):
                    tt += theta[k] * theta[k]
                if not (math.sqrt(xx) <= ESCAPE_NORM and math.sqrt(tt) <= ESCAPE_NORM):
                    write_diverged(metrics, row, i + 1, dt)
                    diverged = True
                    break
            if diverged:
                continue
            t = n_steps * dt
            ee = 0.0
            for j in range(n):
                if given_reference:
                    ej = x[j] - xd_given[n_steps, j]
                else:
                    ej = x[j] - (0.5 + math.sin(omega[j] * t))
                ee += ej * ej
            write_finished(metrics, row, n_steps, dt, cost, ee_sum, ff_sum, uu_sum,
                           math.sqrt(ee), tail)
        return n_rec

    return run_kernel

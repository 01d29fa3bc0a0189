"""Public entry points of the closed loop: validate, preprocess, call the jitted kernels.

:func:`simulate` runs a batch of Monte Carlo runs (one row of initial weights each) on one
plant and returns their metrics; :func:`simulate_trace` re-runs one of them with its time
series recorded. Both only check and convert their arguments
(:mod:`~resnet_mc.kernels.arguments`) before calling down to the
kernel of their :class:`~resnet_mc.kernels.scenario.Variant`
(:func:`~resnet_mc.kernels.batched.batch_kernel_for`,
:func:`~resnet_mc.kernels.closed_loop.per_run_kernel_for`); a user's plant goes to them as
its C callback (:func:`~resnet_mc.kernels.user_plant.plant_callback`).

The batched kernel holds the paper's controller (ρ = sgn, no input gain, the gradient law
and its modifications); a boundary-layer robust term, the projection law or an input gain
runs in the per-run kernel whatever ``method`` says (same equations, one run at a time).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from resnet_mc.kernels.arguments import (
    checked_controller,
    checked_plant,
    hidden_width,
    layout_args,
)
from resnet_mc.kernels.batched import batch_kernel_for
from resnet_mc.kernels.closed_loop import (
    METRIC_FIELDS,
    N_METRICS,
    PLANT_RAISED,
    per_run_kernel_for,
)
from resnet_mc.kernels.layout import NetworkLayout
from resnet_mc.kernels.scenario import (
    Scenario,
    Variant,
    checked_scenario,
    finite_array,
    scenario_arrays,
)
from resnet_mc.kernels.user_plant import (
    PlantRaised,
    gain_callback,
    no_function,
    plant_callback,
    raised_at,
)
from resnet_mc.kernels.vocabulary import DEFAULT_LANES

METHODS: tuple[str, ...] = ("batched", "per-run")


class RunMetrics(NamedTuple):
    """Per-run results; every field is an array with one entry per run (see closed_loop)."""

    cost: np.ndarray
    e_rms: np.ndarray
    f_tilde_rms: np.ndarray
    u_rms: np.ndarray
    e_final: np.ndarray
    e_tail_max: np.ndarray
    t_end: np.ndarray
    steps: np.ndarray
    diverged: np.ndarray
    #: 0, or :data:`~resnet_mc.kernels.closed_loop.PLANT_NONFINITE`: a user's plant
    #: returned a non-finite f(x) at t_end, x finite (the run stopped there, not diverged);
    #: :data:`~resnet_mc.kernels.closed_loop.GAIN_SINGULAR`: its input gain g(x̂, t_end)
    #: was singular or not finite.
    plant_fault: np.ndarray

    @classmethod
    def from_array(cls, metrics: np.ndarray) -> RunMetrics:
        cols = {name: metrics[:, c].copy() for c, name in enumerate(METRIC_FIELDS)}
        cols["steps"] = cols["steps"].astype(np.int64)
        cols["diverged"] = cols["diverged"].astype(bool)
        cols["plant_fault"] = cols["plant_fault"].astype(np.int64)
        return cls(**cols)


class Trace(NamedTuple):
    """Time series of one run, sampled every ``record_every`` steps (i = 0, k, 2k, …)."""

    t: np.ndarray
    e_norm: np.ndarray
    f_tilde_norm: np.ndarray
    u_norm: np.ndarray
    e: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    weights: np.ndarray
    weight_indices: np.ndarray
    metrics: RunMetrics
    #: The plant's input u, the paper's control law v (u = g(x̂, t)⁻¹ v with an input gain,
    #: else v = u) and the disturbance d (0 without one), each (samples, n).
    u: np.ndarray | None = None
    v: np.ndarray | None = None
    d: np.ndarray | None = None


def simulate(
    layout: NetworkLayout,
    A: np.ndarray,
    x0: np.ndarray,
    omega: np.ndarray,
    theta0: np.ndarray,
    *,
    dt: float,
    n_steps: int,
    sigma_e: float,
    sigma_s: float,
    gamma: float,
    adaptation: str = "gradient",
    sigma_theta: float = 0.0,
    gradient_layout: str = "consistent",
    q: float = 1.0,
    r: float = 0.01,
    method: str = "batched",
    lanes: int = DEFAULT_LANES,
    scenario: Scenario | None = None,
    robust: str = "sgn",
    robust_width: float = 0.0,
    theta_bar: float = 0.0,
) -> RunMetrics:
    """Simulate Monte Carlo runs of the closed loop on one plant.

    Parameters
    ----------
    layout : NetworkLayout
        The architecture (:func:`~resnet_mc.kernels.layout.network_layout`), its activation
        included.
    A, x0, omega : ndarray
        The plant (n × 6n), the initial state (n,) and the reference frequencies (n,). A is
        None with a scenario's drift, ω None with a scenario's reference.
    theta0 : ndarray, shape (B, P) or (P,)
        Initial weights, one row per run.
    dt, n_steps : float, int
        Euler step and number of steps (T = n_steps · dt).
    sigma_e, sigma_s, gamma : float
        Feedback gain, sliding-mode gain (0 turns it off) and adaptation gain Γ = γI.
    adaptation : {"gradient", "e-mod", "sigma-mod", "projection"}
    sigma_theta : float
        Modification gain σ_θ (ignored by ``"gradient"``).
    gradient_layout : {"consistent", "authors-code"}
    q, r : float
        Cost weights, Q = qI and R = rI.
    method : {"batched", "per-run"}
        The SIMD kernel over runs (fast; the pipeline's) or one run at a time (reference).
        They give the same numbers. A robust term other than sgn, the projection law or an
        input gain run in the per-run kernel either way.
    lanes : int
        Runs advanced together by the batched kernel.
    scenario : Scenario, optional
        A plant, reference, disturbance or measurement noise other than the paper's
        (:mod:`~resnet_mc.kernels.scenario`; per-run arrays have one row per run of
        ``theta0``). Default: the paper's closed loop.
    robust : {"sgn", "sat", "tanh"}
        ρ(e) of the control law: sgn(e) (the paper's), clip(e/ε, −1, 1) or tanh(e/ε).
    robust_width : float
        ε > 0 of ``"sat"`` and ``"tanh"`` (ignored by ``"sgn"``).
    theta_bar : float
        θ̄ > 0, the radius of the projection law (ignored by the other laws).

    Returns
    -------
    RunMetrics
        One entry per row of ``theta0``. The core is jit-compiled.

    Raises
    ------
    ValueError
        An argument of the wrong shape or value; a NaN or ±inf entry of ``A``, ``x0``,
        ``omega``, ``theta0`` or a scenario's array (the message names the argument and the
        first such entry).
    PlantRaised
        A scenario's ``drift`` raised in a run (the first such row: its t, x and the
        exception); a ``ValueError``.
    """
    ctl = checked_controller(dt, n_steps, sigma_e, sigma_s, gamma, adaptation, sigma_theta,
                      gradient_layout, q, r, robust, robust_width, theta_bar)
    theta0 = np.ascontiguousarray(theta0, dtype=np.float64)
    if theta0.ndim == 1:
        theta0 = theta0[None, :]
    if theta0.ndim != 2 or theta0.shape[1] != layout.n_weights:
        raise ValueError(
            f"theta0 must have shape (runs, {layout.n_weights}) for this {layout.kind} network,"
            f" got {theta0.shape}"
        )
    scenario = checked_scenario(scenario, n=layout.n, runs=theta0.shape[0],
                                n_steps=ctl.n_steps)
    A, x0, omega = checked_plant(layout, A, x0, omega, scenario)
    finite_array("theta0", theta0)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    metrics = np.zeros((theta0.shape[0], N_METRICS))
    if theta0.shape[0] == 0:
        return RunMetrics.from_array(metrics)
    variant = Variant(layout.activation_code)
    arrays = kernel_scenario(scenario, theta0.shape[0], layout.n)
    if method == "batched":
        if isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer)) or lanes < 1:
            raise ValueError(f"lanes must be a positive integer, got {lanes!r}")
    if method == "batched" and batched_holds(scenario, robust, adaptation):
        kernel = batch_kernel_for(layout.n, hidden_width(layout), int(lanes), variant)
        kernel(A, x0, omega, theta0, *layout_args(layout), *ctl.paper, metrics, arrays)
    else:
        per_run_kernel_for(variant)(
            A, x0, omega, theta0, *layout_args(layout), *ctl, 0, np.zeros(0, dtype=np.int64),
            *_recording(0, layout.n, 0), metrics, arrays)
    _raise_forchecked_plant(metrics, scenario, arrays)
    return RunMetrics.from_array(metrics)


def kernel_scenario(scenario: Scenario | None, runs: int, n: int) -> tuple:
    """The kernels' last argument, of one type for every scenario: the scenario's arrays,
    the plant's C callback, the (runs, n) array of the x a failed call of it saw, the input
    gain's C callback and ``[plant, gain]``, 1 where that callback is the user's (else it is
    :func:`~resnet_mc.kernels.user_plant.no_function`, never called)."""
    arrays = scenario_arrays(scenario)
    scenario = scenario or Scenario()
    drift, gain = scenario.drift, scenario.input_gain
    return (*arrays,
            no_function() if drift is None else plant_callback(drift, scenario.params),
            np.zeros((runs if drift is not None else 0, n)),
            no_function() if gain is None else gain_callback(gain, scenario.params),
            np.array([drift is not None, gain is not None], dtype=np.int64))


def batched_holds(scenario: Scenario | None, robust: str, adaptation: str) -> bool:
    """Whether the batched kernel holds this controller and scenario: ρ = sgn, a law other
    than projection and no input gain (those run in the per-run kernel)."""
    return robust == "sgn" and adaptation != "projection" \
        and (scenario is None or scenario.input_gain is None)


def _raise_forchecked_plant(metrics: np.ndarray, scenario: Scenario | None, arrays: tuple) -> None:
    """:class:`PlantRaised` for the first run whose plant raised, if any."""
    if scenario is None or scenario.drift is None:
        return
    raised = np.flatnonzero(metrics[:, METRIC_FIELDS.index("plant_fault")] == PLANT_RAISED)
    if raised.size:
        row = int(raised[0])
        x = arrays[7][row].copy()
        t = float(metrics[row, METRIC_FIELDS.index("t_end")])
        error = raised_at(scenario.drift, scenario.params, x, t)
        if error is None and scenario.input_gain is not None:  # it was g(x, t) that raised
            error = raised_at(scenario.input_gain, scenario.params, x, t)
        raise PlantRaised(row, t, x, error)


def _recording(samples: int, n: int, weights: int) -> tuple[np.ndarray, ...]:
    """The per-run kernel's recording arrays: ``rec_t, rec_norms, rec_e, rec_x, rec_xd,
    rec_w, rec_inputs`` for ``samples`` samples of ``n`` states and ``weights`` weights."""
    return (np.zeros(samples), np.zeros((samples, 3)), np.zeros((samples, n)),
            np.zeros((samples, n)), np.zeros((samples, n)), np.zeros((samples, weights)),
            np.zeros((samples, 3, n)))


def simulate_trace(
    layout: NetworkLayout,
    A: np.ndarray,
    x0: np.ndarray,
    omega: np.ndarray,
    theta0: np.ndarray,
    *,
    dt: float,
    n_steps: int,
    sigma_e: float,
    sigma_s: float,
    gamma: float,
    adaptation: str = "gradient",
    sigma_theta: float = 0.0,
    gradient_layout: str = "consistent",
    q: float = 1.0,
    r: float = 0.01,
    record_every: int = 1,
    weight_indices: np.ndarray | None = None,
    scenario: Scenario | None = None,
    robust: str = "sgn",
    robust_width: float = 0.0,
    theta_bar: float = 0.0,
) -> Trace:
    """Re-simulate one run with its time series recorded (for figures and ``mc trace``).

    Samples steps i = 0, k, 2k, … (k = ``record_every``) before each update: t, ‖e‖,
    ‖f̃‖, ‖u‖, e, x, x_d, θ̂[weight_indices] (default: the first ten weights, or all of
    them if there are fewer), and the inputs u, v and d. A diverged run's series stops at
    the last step it took. Same arguments as :func:`simulate` for one run (a scenario's
    per-run arrays have one row); the core is jit-compiled.
    """
    ctl = checked_controller(dt, n_steps, sigma_e, sigma_s, gamma, adaptation, sigma_theta,
                      gradient_layout, q, r, robust, robust_width, theta_bar)
    scenario = checked_scenario(scenario, n=layout.n, runs=1, n_steps=ctl.n_steps)
    A, x0, omega = checked_plant(layout, A, x0, omega, scenario)
    theta0 = np.ascontiguousarray(theta0, dtype=np.float64)
    if theta0.shape != (layout.n_weights,):
        raise ValueError(f"theta0 must have shape ({layout.n_weights},), got {theta0.shape}")
    finite_array("theta0", theta0)
    if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) \
            or record_every < 1:
        raise ValueError(f"record_every must be a positive integer, got {record_every!r}")
    if weight_indices is None:
        weight_indices = np.arange(min(10, layout.n_weights), dtype=np.int64)
    weight_indices = np.ascontiguousarray(weight_indices, dtype=np.int64)
    if weight_indices.ndim != 1 or np.any(weight_indices < 0) \
            or np.any(weight_indices >= max(layout.n_weights, 1)) \
            or (layout.n_weights == 0 and weight_indices.size):
        raise ValueError(f"weight_indices must be indices into the {layout.n_weights} weights")
    k = int(record_every)
    recording = _recording((ctl.n_steps + k - 1) // k, layout.n, weight_indices.shape[0])
    rec_t, rec_norms, rec_e, rec_x, rec_xd, rec_w, rec_inputs = recording
    metrics = np.zeros((1, N_METRICS))
    kernel = per_run_kernel_for(Variant(layout.activation_code))
    arrays = kernel_scenario(scenario, 1, layout.n)
    got = kernel(A, x0, omega, theta0[None, :], *layout_args(layout), *ctl, k, weight_indices,
                 *recording, metrics, arrays)
    _raise_forchecked_plant(metrics, scenario, arrays)
    return Trace(
        t=rec_t[:got],
        e_norm=rec_norms[:got, 0].copy(),
        f_tilde_norm=rec_norms[:got, 1].copy(),
        u_norm=rec_norms[:got, 2].copy(),
        e=rec_e[:got],
        x=rec_x[:got],
        x_d=rec_xd[:got],
        weights=rec_w[:got],
        weight_indices=weight_indices,
        metrics=RunMetrics.from_array(metrics),
        u=rec_inputs[:got, 0].copy(),
        v=rec_inputs[:got, 1].copy(),
        d=rec_inputs[:got, 2].copy(),
    )

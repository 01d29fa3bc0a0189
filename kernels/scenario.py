"""The world a closed loop runs in beyond the paper's: :class:`Scenario` and its :class:`Variant`.

The paper's loop is ẋ = A·y(x) + u with x_d = 0.5 + sin(ω t), the exact state measured and
tanh networks. A :class:`Scenario` replaces any part of it, as arrays and a function:

- ``drift``: a plant ẋ = f(x) + u of the user's, a Numba-compiled ``drift(x, params)``
  returning f(x) as an array of shape (n,), with ``params`` a float64 array or a named
  tuple of floats (A is unused);
- ``reference``: the tables ``(x_d, ẋ_d)`` of the reference at t_i = i·dt, i = 0 … N, each
  (N + 1, n) (ω is unused);
- ``disturbance``: d(t_i) added to the input, ẋ = f(x) + u + d, i = 0 … N − 1: one table
  (N, n) for every run, or one per run (B, N, n);
- ``input_gain``: with a user's ``drift``, a Numba-compiled ``gain(x, params)`` (or
  ``gain(x, t, params)``) returning g(x, t) (n, n): the plant is ẋ = f(x, t) + g(x, t) u + d,
  the controller applies u = g(x̂, t)⁻¹ v to the paper's v (eq:u) by a linear solve;
- ``measurement_noise``: v_i (B, N, n), the controller sees x̂ = x + v and ê = x̂ − x_d in
  place of x and e: u = ẋ_d − Φ(x̂) − σ_e ê − σ_s sgn(ê), θ̂̇ = γ Φ′(x̂)ᵀ ê (and ‖ê‖ in the
  e-modification). The metrics stay those of the true state: J, ‖e_rms‖, e_tail_max and
  ‖e(T)‖ of e = x − x_d, ‖f̃_rms‖ of f̃ = f(x) − Φ(x̂) (the model error the loop acts on),
  and the divergence test of x.

The kernels take no randomness: noise arrives drawn (``resnet_mc.pipeline.randomness``).
What a kernel is compiled for is its :class:`Variant`, the activation of its network
(and the batched kernel's sizes). Every part of a scenario is run-time data: one compiled
kernel runs the paper's loop and every scenario of a network, each part read where its
array is not empty, a user's plant and input gain called through C callbacks of one type.
:func:`checked_scenario` validates a scenario for a call of the kernels and
:func:`scenario_arrays` packs it for their last argument.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

#: The disturbance the kernels read (run-time): none, one table for all runs, or one per run.
NO_DISTURBANCE, SHARED_DISTURBANCE, RUN_DISTURBANCE = 0, 1, 2
#: The robust term's code (run-time): ρ(e) = sgn(e) (the paper's), clip(e/ε, −1, 1),
#: tanh(e/ε) (:data:`~resnet_mc.kernels.vocabulary.ROBUST_TERMS`).
ROBUST_SGN, ROBUST_SAT, ROBUST_TANH = 0, 1, 2


class Scenario(NamedTuple):
    """The parts of the closed loop that differ from the paper's (see the module docstring).

    Attributes
    ----------
    drift : Numba dispatcher or None
        ``drift(x, params) -> (n,)``; None: f(x) = A·y(x).
    params : ndarray, named tuple of floats, or None
        ``drift``'s parameters (a float64 vector, or e.g. ``params.rho`` in a named tuple).
    reference : (ndarray, ndarray) or None
        ``(x_d, ẋ_d)``, each (n_steps + 1, n); None: x_d = 0.5 + sin(ω t).
    disturbance : ndarray or None
        d(t_i), (n_steps, n) for every run or (B, n_steps, n) one per run; None: d = 0.
    measurement_noise : ndarray or None
        v_i, (B, n_steps, n); None: the controller sees x.
    input_gain : Numba dispatcher or None
        ``gain(x, params) -> (n, n)`` or ``gain(x, t, params)``, with ``drift`` and its
        ``params``; None: g = I (ẋ = f + u + d).
    """

    drift: Any = None
    params: np.ndarray | None = None
    reference: tuple[np.ndarray, np.ndarray] | None = None
    disturbance: np.ndarray | None = None
    measurement_noise: np.ndarray | None = None
    input_gain: Any = None


class Variant(NamedTuple):
    """The compile-time choice of one closed-loop kernel beyond its sizes: the activation
    code of its network (:data:`~resnet_mc.kernels.vocabulary.ACTIVATIONS`)."""

    activation: int = 0


#: The paper's networks' variant (tanh), which every scenario of them shares.
PAPER = Variant()


def scenario_arrays(scenario: Scenario | None) -> tuple[np.ndarray, ...]:
    """``(params, x_d, ẋ_d, shared d, per-run d, v)``, an empty array for each part not given.

    One tuple type for every scenario: the kernels read a part where its array is not empty.
    ``params`` is a float64 vector (a tuple's values in order), as the kernels pass it to a
    user's plant (:mod:`~resnet_mc.kernels.user_plant` rebuilds the tuple for ``drift``).
    """
    scenario = scenario or Scenario()
    empty2, empty3 = np.zeros((0, 0)), np.zeros((0, 0, 0))
    xd, xd_dot = scenario.reference if scenario.reference is not None else (empty2, empty2)
    d = scenario.disturbance
    params = scenario.params
    return (
        np.zeros(0) if params is None else np.ascontiguousarray(params, dtype=np.float64),
        xd, xd_dot,
        d if d is not None and d.ndim == 2 else empty2,
        d if d is not None and d.ndim == 3 else empty3,
        empty3 if scenario.measurement_noise is None else scenario.measurement_noise,
    )


def finite_array(name: str, arr: np.ndarray) -> None:
    """Refuse NaN or ±inf entries, which the kernels would carry into every metric."""
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite; {name}[{', '.join(map(str, where))}] = "
                         f"{float(arr[where])!r} ({int(bad.sum())} of {arr.size} entries are "
                         "not finite)")


def _table(name: str, value: object, shapes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape not in shapes:
        allowed = " or ".join(str(shape) for shape in shapes)
        raise ValueError(f"{name} must have shape {allowed}, got {arr.shape}")
    finite_array(name, arr)
    return arr


def checked_scenario(scenario: Scenario | None, *, n: int, runs: int,
                     n_steps: int) -> Scenario | None:
    """``scenario`` with its arrays as C-contiguous float64, for ``runs`` runs of ``n_steps``.

    Raises
    ------
    ValueError
        A part of the wrong shape or with a NaN or ±inf entry (the message names it), or a
        ``drift`` that is not a Numba-compiled function.
    """
    if scenario is None:
        return None
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    drift, params = scenario.drift, scenario.params
    if drift is not None and not hasattr(drift, "py_func"):
        raise ValueError("scenario.drift must be a Numba-compiled function "
                         f"(numba.njit(drift)), got {drift!r}")
    gain = scenario.input_gain
    if gain is not None and (drift is None or not hasattr(gain, "py_func")):
        raise ValueError("scenario.input_gain must be a Numba-compiled function "
                         "(numba.njit(gain)) beside a scenario.drift, got "
                         f"{gain!r} with drift {drift!r}")
    if isinstance(params, tuple):
        if not all(isinstance(v, float) for v in params):
            raise ValueError(f"scenario.params as a tuple must hold floats, got {params!r}")
        finite_array("scenario.params", np.array(params, dtype=np.float64))
    elif params is not None:
        params = np.ascontiguousarray(params, dtype=np.float64)
        if params.ndim != 1:
            raise ValueError(f"scenario.params must be a vector, got shape {params.shape}")
        finite_array("scenario.params", params)
    reference = scenario.reference
    if reference is not None:
        if len(reference) != 2:
            raise ValueError("scenario.reference must be (x_d, xd_dot), two tables")
        reference = tuple(_table(f"scenario.reference[{k}]", table, ((n_steps + 1, n),))
                          for k, table in enumerate(reference))
    disturbance = scenario.disturbance
    if disturbance is not None:
        disturbance = _table("scenario.disturbance", disturbance,
                             ((n_steps, n), (runs, n_steps, n)))
    noise = scenario.measurement_noise
    if noise is not None:
        noise = _table("scenario.measurement_noise", noise, ((runs, n_steps, n),))
    return Scenario(drift, params, reference, disturbance, noise, gain)

"""What the kernels get for runs of a study: A, x0, ω and a :class:`resnet_mc.kernels.Scenario`.

:func:`kernel_inputs` turns a plant instance, a grid point's
:class:`~resnet_mc.pipeline.study.settings.ScenarioSpec` and its simulation into the
arguments of :func:`resnet_mc.kernels.simulate` (and ``simulate_trace``) for the Monte Carlo
runs ``seeds``. The paper's scenario gives no ``Scenario`` at all (None): the kernels then
run exactly the code and arithmetic they always did. Otherwise:

- a Python plant's drift (and its input gain g), compiled once per process, and its params
  as a named tuple;
- the reference as tables at t_i = i·dt: the sinusoid's (``kernels.sinusoid_tables``) or the
  Python function's (:func:`reference_tables`, cached per process);
- the disturbance: the sinusoid A_i sin(2π f_i t + φ_i) or a Python d(t, params)
  (:func:`disturbance_table`, params the plant's) as one table for all runs, white noise as
  (σ/√dt)·w with each run's draws w, the measurement noise as σ_v·v
  (:func:`resnet_mc.pipeline.randomness.noise_draws`: each seed's own stream).

Numba is imported only when a scenario needs the kernels, so that reading a study does not.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from resnet_mc.pipeline.randomness import Plant, noise_draws
from resnet_mc.pipeline.study.settings import Disturbance, Reference, ScenarioSpec, Simulation
from resnet_mc.pipeline.study.user_code import UserCodeError, parameters


class KernelInputs(NamedTuple):
    """``simulate(layout, A, x0, omega, theta0, ..., scenario=scenario)``'s plant arguments."""

    A: np.ndarray | None
    x0: np.ndarray
    omega: np.ndarray | None
    scenario: Any


def kernel_inputs(plant: Plant, scenario: ScenarioSpec, simulation: Simulation,
                  seeds: Sequence[int]) -> KernelInputs:
    """The kernels' plant arguments for the runs ``seeds`` (their order is the rows').

    Parameters
    ----------
    plant : Plant
        The grid point's plant instance (``point.study.plant.plant(plant_seed)``).
    scenario : ScenarioSpec
        The grid point's reference and disturbance (``point.study.scenario``).
    simulation : Simulation
        Its step and horizon.
    seeds : sequence of int
        The Monte Carlo seeds of the runs: each one's noise comes from its own stream.

    Returns
    -------
    KernelInputs
        ``scenario`` is None for the paper's world (plant, reference, no disturbance).
    """
    n, dt, n_steps = plant.n, simulation.dt, simulation.n_steps
    reference = None
    if not scenario.reference.is_paper:
        reference = reference_tables(scenario.reference, _key(plant.omega), n, dt, n_steps)
    disturbance, noise = _disturbance(scenario.disturbance, seeds, n, dt, n_steps)
    if scenario.disturbance.kind == "python":
        disturbance = disturbance_table(scenario.disturbance.function, plant.params, n, dt,
                                        n_steps)
    if plant.drift is None and reference is None and disturbance is None and noise is None:
        return KernelInputs(plant.A, plant.x0, plant.omega, None)
    from resnet_mc import kernels

    drift = params = gain = None
    if plant.drift is not None:
        drift, params = plant.drift.compiled(), parameters(plant.params)
    if getattr(plant, "input_gain", None) is not None:
        gain = plant.input_gain.compiled()
    return KernelInputs(plant.A, plant.x0, plant.omega,
                        kernels.Scenario(drift=drift, params=params, reference=reference,
                                         disturbance=disturbance, measurement_noise=noise,
                                         input_gain=gain))


def _key(omega: np.ndarray | None) -> tuple[float, ...] | None:
    return None if omega is None else tuple(float(w) for w in omega)


@functools.lru_cache(maxsize=16)
def reference_tables(reference: Reference, omega: tuple[float, ...] | None, n: int, dt: float,
                     n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x_d, ẋ_d)`` at t_i = i·dt, i = 0 … n_steps, each (n_steps + 1, n) (cached).

    Raises
    ------
    UserCodeError
        A Python reference that does not compile, or returns other than two finite arrays of
        shape (n,) (the message names the first such t).
    """
    if reference.kind == "sinusoid":
        from resnet_mc import kernels

        assert omega is not None
        return kernels.sinusoid_tables(reference.offset, reference.amplitude, np.array(omega),
                                       reference.phase, dt=dt, n_steps=n_steps)
    function = reference.function
    assert function is not None
    xd, xd_dot = np.empty((n_steps + 1, n)), np.empty((n_steps + 1, n))
    call = f"{function.function}(t) of {function.path}"
    for i in range(n_steps + 1):
        t = i * dt
        try:
            value = function.call(t)
        except UserCodeError:
            raise
        except Exception as exc:  # noqa: BLE001 - whatever the user's function raises
            raise UserCodeError(f"{call} raised {type(exc).__name__} at t = {t!r}: "
                                f"{exc}") from None
        if not (isinstance(value, tuple) and len(value) == 2
                and all(isinstance(v, np.ndarray) and v.shape == (n,) for v in value)):
            raise UserCodeError(f"{call} must return (x_d, xd_dot), two arrays of shape "
                                f"({n},); got {_shape_of(value)} at t = {t!r}")
        if not (np.isfinite(value[0]).all() and np.isfinite(value[1]).all()):
            raise UserCodeError(f"{call} must be finite; at t = {t!r} it is "
                                f"{value[0].tolist()}, {value[1].tolist()}")
        xd[i], xd_dot[i] = value
    return xd, xd_dot


@functools.lru_cache(maxsize=16)
def disturbance_table(function: Any, params: tuple[tuple[str, float], ...], n: int, dt: float,
                      n_steps: int) -> np.ndarray:
    """d(t_i, params) for i = 0 … n_steps − 1, shape (n_steps, n) (cached): a Python
    disturbance ``function`` (a UserFunction) with the plant's ``params``.

    Raises
    ------
    UserCodeError
        A function that does not compile, raises, or returns other than a finite array of
        shape (n,) (the message names the first such t).
    """
    table = np.empty((n_steps, n))
    call = f"{function.function}(t, params) of {function.path}"
    named = parameters(params)
    for i in range(n_steps):
        t = i * dt
        try:
            value = function.call(t, named)
        except UserCodeError:
            raise
        except Exception as exc:  # noqa: BLE001 - whatever the user's function raises
            raise UserCodeError(f"{call} raised {type(exc).__name__} at t = {t!r}: "
                                f"{exc}") from None
        if not (isinstance(value, np.ndarray) and value.shape == (n,)):
            raise UserCodeError(f"{call} must return an array of shape ({n},), one entry per "
                                f"state; got {_shape_of(value)} at t = {t!r}")
        if not np.isfinite(value).all():
            raise UserCodeError(f"{call} must be finite; at t = {t!r} it is {value.tolist()}")
        table[i] = value
    return table


def _shape_of(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(_shape_of(v) for v in value) + ")"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    return type(value).__name__


def _disturbance(disturbance: Disturbance, seeds: Sequence[int], n: int, dt: float,
                 n_steps: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """d (a table for every run, or one per run) and v of the runs ``seeds``; None for none."""
    white = disturbance.kind == "white" and disturbance.intensity > 0.0
    measured = disturbance.measurement_noise > 0.0
    w, v = noise_draws(seeds, n_steps, n, white=white, measurement=measured)
    d = None if w is None else (disturbance.intensity / math.sqrt(dt)) * w
    if disturbance.kind == "sinusoid" and np.any(np.asarray(disturbance.amplitude) > 0.0):
        from resnet_mc import kernels

        f = disturbance.frequency  # ω_i = 2π f_i, each as the one number of before
        omega = (np.full(n, 2.0 * math.pi * f) if not isinstance(f, tuple)
                 else np.array([2.0 * math.pi * fi for fi in f]))
        values, _ = kernels.sinusoid_tables(0.0, disturbance.amplitude, omega,
                                            disturbance.phase, dt=dt, n_steps=n_steps)
        d = values[:n_steps]
    return d, None if v is None else disturbance.measurement_noise * v

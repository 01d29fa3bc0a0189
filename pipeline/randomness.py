"""The randomness convention: every random number of a study comes from here.

A run is reproducible by any other tool from three integers and the study's settings. Each
purpose has its own stream, a :class:`numpy.random.SeedSequence` of the seed with its own
``spawn_key``, so no two purposes ever share random numbers, even for equal seeds:

- **Plant** of draw ``plant_seed``:
  ``rng = numpy.random.default_rng(numpy.random.SeedSequence(plant_seed, spawn_key=(0,)))``,
  then, in this order, ``A = rng.uniform(0, a, (n, 6n))``, ``x0 = rng.uniform(0, 2, n)``,
  ``omega = rng.uniform(0, w, n)`` with ``a = plant.bound`` (0.1) and
  ``w = reference.omega_max`` (20), the paper's.
- **Initial weights** of Monte Carlo run ``seed``:
  ``numpy.random.default_rng(numpy.random.SeedSequence(seed, spawn_key=(1,))).uniform(-a, a, P)``
  with ``a = monte_carlo.weight_init`` and ``P`` the network's number of weights, in the
  kernels' flat layout (matrix by matrix in network order, each matrix in C order; see
  :mod:`resnet_mc.kernels`).
- **Disturbance and measurement noise** of Monte Carlo run ``seed`` (where the study has
  them): ``rng = numpy.random.default_rng(numpy.random.SeedSequence(seed, spawn_key=(2,)))``,
  then, in this order, ``w = rng.standard_normal((N, n))`` for a white-noise input
  disturbance, d_i = (σ / √dt)·w_i, and ``v = rng.standard_normal((N, n))`` for the
  measurement noise, v_i = σ_v·v_i (N = t_final / dt steps).

- **Drawn parameters of a Python plant** of draw ``plant_seed`` (a ``params`` entry or
  ``x0`` given as a distribution): the plant stream again,
  ``rng = numpy.random.default_rng(numpy.random.SeedSequence(plant_seed, spawn_key=(0,)))``,
  then one draw per distribution entry of ``params`` in the order the study file lists them
  (``rng.uniform(lo, hi)``, ``rng.normal(mean, sd)``, ``rng.lognormal(mu, sigma)``), then,
  where x0 is drawn, ``x0 = rng.uniform(lo, hi)`` with the two arrays of its bounds
  (:func:`draw_parameters`). A Python plant has no A, so the stream is its alone.

(Before results schema 3 both used ``default_rng(seed)`` directly, so run ``s``'s first
weights were an affine image of plant ``s``'s ``A``: the Monte Carlo runs were not
independent of the plant draw.)

A plant may instead be given as numbers in a file (``plant.file``); it is then a
:class:`Plant` too and no random number is drawn for it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The ``spawn_key`` of each purpose's :class:`numpy.random.SeedSequence`.
PLANT_STREAM = 0
WEIGHT_STREAM = 1
NOISE_STREAM = 2

#: The paper's plant draw: A ~ U(0, PAPER_BOUND), ω ~ U(0, PAPER_OMEGA_MAX).
PAPER_BOUND = 0.1
PAPER_OMEGA_MAX = 20.0


def stream(seed: int, purpose: int) -> np.random.Generator:
    """The generator of ``purpose`` (:data:`PLANT_STREAM`, :data:`WEIGHT_STREAM`,
    :data:`NOISE_STREAM`) for ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(purpose,)))


@dataclass(frozen=True, eq=False)
class Plant:
    """One plant instance: ẋ = A·y(x) + u, x(0) = x0, reference x_d,i = 0.5 + sin(ω_i t).

    A plant of a study's Python module has no A: ``drift`` names its function (a
    :class:`~resnet_mc.pipeline.study.user_code.UserFunction`) and ``params`` its
    parameters, in the study file's order. ``omega`` is None where the study gives no
    sinusoid frequencies (a Python reference).

    Attributes
    ----------
    A : ndarray, shape (n, 6n), or None
    x0 : ndarray, shape (n,)
    omega : ndarray, shape (n,), or None
    drift : UserFunction or None
    params : tuple of (name, value)
    """

    A: np.ndarray | None = field(repr=False)
    x0: np.ndarray = field(repr=False)
    omega: np.ndarray | None = field(repr=False)
    drift: Any = None
    params: tuple[tuple[str, float], ...] = ()
    #: A Python plant's input gain g (a UserFunction of the drift's module), or None: g = I.
    input_gain: Any = None

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.x0.shape[0])


def draw_plant(plant_seed: int, n: int, bound: float = PAPER_BOUND,
               omega_max: float = PAPER_OMEGA_MAX) -> Plant:
    """Draw the plant of ``plant_seed`` (A, then x0, then omega from its plant stream).

    Parameters
    ----------
    plant_seed : int
        Seed of the plant stream, ``stream(plant_seed, PLANT_STREAM)``.
    n : int
        State dimension.
    bound : float
        a of A ~ U(0, a) (the paper's 0.1).
    omega_max : float
        The reference frequencies ω ~ U(0, omega_max) (the paper's 20).

    Returns
    -------
    Plant
    """
    rng = stream(plant_seed, PLANT_STREAM)
    A = rng.uniform(0.0, bound, (n, 6 * n))
    x0 = rng.uniform(0.0, 2.0, n)
    omega = rng.uniform(0.0, omega_max, n)
    return Plant(A=A, x0=x0, omega=omega)


#: ``[plant] params`` distributions: name -> how one value is drawn from ``rng`` and (a, b).
DISTRIBUTIONS: dict[str, Any] = {
    "uniform": lambda rng, a, b: rng.uniform(a, b),
    "normal": lambda rng, a, b: rng.normal(a, b),
    "lognormal": lambda rng, a, b: rng.lognormal(a, b),
}


def draw_parameters(plant_seed: int, distributions: Sequence[tuple[str, float, float]],
                    x0_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
                    ) -> tuple[list[float], np.ndarray | None]:
    """The drawn parameters of a Python plant's draw ``plant_seed`` (see the module's text).

    Parameters
    ----------
    plant_seed : int
        Seed of the plant stream, ``stream(plant_seed, PLANT_STREAM)``.
    distributions : sequence of (kind, a, b)
        The distribution entries of ``params`` in the study file's order: ``kind`` one of
        :data:`DISTRIBUTIONS`, (a, b) its [lo, hi], [mean, sd] or [mu, sigma].
    x0_bounds : (lo, hi), optional
        The bounds of a drawn x0 (n each), drawn after every parameter.

    Returns
    -------
    (list of float, ndarray or None)
        One value per distribution, in order, and x0 (shape (n,)) or None.
    """
    rng = stream(plant_seed, PLANT_STREAM)
    values = [float(DISTRIBUTIONS[kind](rng, a, b)) for kind, a, b in distributions]
    x0 = None
    if x0_bounds is not None:
        lo, hi = (np.asarray(bound, dtype=np.float64) for bound in x0_bounds)
        x0 = np.asarray(rng.uniform(lo, hi), dtype=np.float64)
    return values, x0


def initial_weights(seeds: Sequence[int], n_weights: int, weight_init: float) -> np.ndarray:
    """Initial weight vectors of the Monte Carlo runs ``seeds``, one row per run.

    Parameters
    ----------
    seeds : sequence of int
        Monte Carlo seeds; row ``k`` is
        ``stream(seeds[k], WEIGHT_STREAM).uniform(-a, a, n_weights)``.
    n_weights : int
        P, the network's number of weights (0 for the ``none`` architecture).
    weight_init : float
        a, the half-width of the uniform distribution.

    Returns
    -------
    ndarray, shape (len(seeds), n_weights), float64, C-contiguous
    """
    theta0 = np.empty((len(seeds), n_weights), dtype=np.float64)
    for row, seed in enumerate(seeds):
        theta0[row] = stream(seed, WEIGHT_STREAM).uniform(-weight_init, weight_init, n_weights)
    return theta0


def noise_draws(seeds: Sequence[int], n_steps: int, n: int, *, white: bool,
                measurement: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The standard normal draws of the Monte Carlo runs ``seeds``' noise, one row per run.

    Parameters
    ----------
    seeds : sequence of int
        Monte Carlo seeds; row ``k`` comes from ``stream(seeds[k], NOISE_STREAM)``.
    n_steps, n : int
        Euler steps and state dimension.
    white, measurement : bool
        Whether the study has a white-noise disturbance (drawn first) and measurement noise
        (drawn second, after the disturbance's draws where there are both).

    Returns
    -------
    (ndarray or None, ndarray or None)
        The disturbance's and the measurement noise's N(0, 1) draws, each (len(seeds),
        n_steps, n) float64, or None where the study has none; the caller scales them.
    """
    shape = (len(seeds), n_steps, n)
    disturbance = np.empty(shape) if white else None
    noise = np.empty(shape) if measurement else None
    for row, seed in enumerate(seeds):
        rng = stream(seed, NOISE_STREAM)
        if disturbance is not None:
            disturbance[row] = rng.standard_normal((n_steps, n))
        if noise is not None:
            noise[row] = rng.standard_normal((n_steps, n))
    return disturbance, noise

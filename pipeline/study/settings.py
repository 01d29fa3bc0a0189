"""The settings of a study: one frozen dataclass per table of a study file, and its keys.

:class:`PlantSpec` (``[plant]``), :class:`Simulation` (``[simulation]``), :class:`Controller`
(``[controller]``, and an architecture's own overrides), :class:`Cost` (``[cost]``),
:class:`MonteCarlo` (``[monte_carlo]``), :class:`Architecture` (one ``[[architecture]]``),
and the scenario's :class:`Reference` (``[reference]``) and :class:`Disturbance`
(``[disturbance]``), together a grid point's :class:`ScenarioSpec`. The ``_*_KEYS``
tuples are the keys each table of a study file may hold.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from resnet_mc.pipeline.randomness import PAPER_BOUND, PAPER_OMEGA_MAX, Plant, draw_plant
from resnet_mc.pipeline.study.user_code import UserFunction

#: ``[plant] kind``: the paper's random A·y(x), a plant file, or a function of a module.
PLANT_KINDS: tuple[str, ...] = ("random-basis", "file", "python")
#: ``[reference] kind``: c + a sin(ω t + φ), or a function ``xd(t) -> (x_d, ẋ_d)``.
REFERENCE_KINDS: tuple[str, ...] = ("sinusoid", "python")
#: ``[disturbance] kind``: d = 0, a sinusoid, Gaussian white noise, or a function
#: ``d(t, params) -> (n,)`` of a module.
DISTURBANCE_KINDS: tuple[str, ...] = ("none", "sinusoid", "white", "python")


@dataclass(frozen=True)
class Controller:
    """Gains and adaptation law of the controller u = ẋ_d − Φ − σ_e e − σ_s ρ(e).

    ``robust`` names ρ: the paper's ``"sgn"``, or a boundary layer of width ``robust_width``
    ε, ``"sat"`` (clip(e/ε, −1, 1)) or ``"tanh"`` (tanh(e/ε)); ``theta_bar`` θ̄ is the
    radius of ``adaptation = "projection"``. Each is 0.0 where unused.
    """

    sigma_e: float
    sigma_s: float
    gamma: float
    adaptation: str = "gradient"
    sigma_theta: float = 0.0
    gradient_layout: str = "consistent"
    robust: str = "sgn"
    robust_width: float = 0.0
    theta_bar: float = 0.0


@dataclass(frozen=True)
class Architecture:
    """One network of a study, with the controller it runs under.

    ``blocks``, ``hidden_layers`` and ``width`` are ``None`` for the weightless kinds
    ``"identity"`` (Φ(x) = x) and ``"none"`` (Φ ≡ 0). ``controller.gamma == 0`` is a frozen
    network: its weights stay θ̂(0). ``activation`` is φ of the hidden layers.
    """

    name: str
    kind: str
    blocks: int | None
    hidden_layers: int | None
    width: int | None
    controller: Controller
    activation: str = "tanh"

    def layout_args(self) -> dict[str, int | str]:
        """Keyword arguments of :func:`resnet_mc.kernels.network_layout` (besides kind, n).

        ``activation`` only where it is not the default tanh, so that the canonical form
        (which holds these) of a tanh network is what it was before activations.
        """
        if self.blocks is None:  # identity, none
            return {}
        args: dict[str, int | str] = {"blocks": self.blocks, "hidden_layers": self.hidden_layers,
                                      "width": self.width}
        if self.activation != "tanh":
            args["activation"] = self.activation
        return args


@dataclass(frozen=True)
class PlantSpec:
    """Where the plant(s) come from: seeds ``[first, last)``, a list of seeds, a file, or a
    function of a Python module (``kind``, one of :data:`PLANT_KINDS`).

    ``seed_list`` holds the plant seeds of ``sweep.plant_seed`` when they are not one
    contiguous range (a contiguous list is stored as ``seeds``, so that it means, and hashes,
    the same as ``plant.seed = [first, last_exclusive]``). A random-basis plant draws A from
    U(0, ``bound``) and its reference frequencies from U(0, ``omega_max``); ``omega``, where
    the study gives them, replaces the drawn (or the file's) frequencies. A Python plant is
    ``drift`` with ``params`` from ``x0``; an entry of ``params``, or ``x0``, may be a
    distribution (:mod:`~resnet_mc.pipeline.study.distributions`), drawn per plant seed.
    """

    n: int
    seeds: tuple[int, int] | None = None
    file: str | None = None
    data: Plant | None = None
    sha256: str | None = None
    seed_list: tuple[int, ...] | None = None
    kind: str = "random-basis"
    bound: float = PAPER_BOUND
    omega_max: float = PAPER_OMEGA_MAX
    omega: tuple[float, ...] | None = None
    drift: UserFunction | None = None
    #: ``g(x, t, params)`` (or ``g(x, params)``) of the drift's module: ẋ = f + g u + d.
    input_gain: UserFunction | None = None
    params: tuple[tuple[str, Any], ...] = ()
    x0: Any = None

    def plant_seeds(self) -> list[int | None]:
        """The plant seeds of the study (``[None]`` for a plant from a file)."""
        if self.seed_list is not None:
            return list(self.seed_list)
        return [None] if self.seeds is None else list(range(*self.seeds))

    @property
    def n_draws(self) -> int:
        """Number of plants (``len(plant_seeds())``, without listing a range's seeds)."""
        if self.seed_list is not None:
            return len(self.seed_list)
        return 1 if self.seeds is None else self.seeds[1] - self.seeds[0]

    def plant(self, plant_seed: int | None) -> Plant:
        """The plant of ``plant_seed`` (the file's or the module's plant for ``None``)."""
        omega = None if self.omega is None else np.array(self.omega)
        if self.kind == "python":
            assert self.x0 is not None
            from resnet_mc.pipeline.study.distributions import drawn

            params, x0 = drawn(self.params, self.x0, plant_seed)  # as given, or drawn
            return Plant(A=None, x0=x0, omega=omega, input_gain=self.input_gain,
                         drift=self.drift, params=params)
        if plant_seed is None:
            assert self.data is not None
            return self.data if omega is None else replace(self.data, omega=omega)
        plant = draw_plant(plant_seed, self.n, self.bound, self.omega_max)
        return plant if omega is None else replace(plant, omega=omega)


@dataclass(frozen=True)
class Simulation:
    """Explicit Euler on ``[0, t_final]`` with step ``dt``."""

    t_final: float
    dt: float

    @property
    def n_steps(self) -> int:
        """Number of Euler steps (``t_final / dt``, an integer by validation)."""
        return round(self.t_final / self.dt)


@dataclass(frozen=True)
class Cost:
    """J = ∫ (q eᵀe + r uᵀu) dt."""

    q: float = 1.0
    r: float = 0.01


@dataclass(frozen=True)
class MonteCarlo:
    """Monte Carlo seeds ``[first, last)`` and the initial-weight half-width."""

    seeds: tuple[int, int]
    weight_init: float

    def seed_range(self) -> range:
        """The Monte Carlo seeds."""
        return range(*self.seeds)


@dataclass(frozen=True)
class Reference:
    """The reference x_d: ``offset + amplitude·sin(ω t + phase)`` (the paper's 0.5 + sin ω t,
    ω_i ~ U(0, ``omega_max``) with the plant or given as ``omega``), or ``function``
    ``xd(t) -> (x_d, ẋ_d)`` of a Python module. Offset, amplitude and phase are a number
    (every state) or one per state."""

    kind: str = "sinusoid"
    offset: float | tuple[float, ...] = 0.5
    amplitude: float | tuple[float, ...] = 1.0
    phase: float | tuple[float, ...] = 0.0
    omega_max: float = PAPER_OMEGA_MAX
    omega: tuple[float, ...] | None = None
    function: UserFunction | None = None

    @property
    def is_paper(self) -> bool:
        """Whether x_d = 0.5 + sin(ω t): the kernels then take ω, no tables."""
        return (self.kind == "sinusoid" and self.offset == 0.5 and self.amplitude == 1.0
                and self.phase == 0.0)


@dataclass(frozen=True)
class Disturbance:
    """The input disturbance d in ẋ = f(x) + u + d and the measurement noise.

    ``kind`` ``"none"``; ``"sinusoid"``: d_i(t) = A_i sin(2π f_i t + φ_i), ``amplitude``
    A, ``frequency`` f (Hz) and ``phase`` φ (rad) each a number (every state) or one per
    state; ``"python"``: ``function`` d(t, params) -> (n,) of a module, ``params`` the
    plant's (an empty named tuple for a plant without);
    ``"white"``: Gaussian white noise of intensity σ, per step
    d_i ~ N(0, σ²/dt). ``measurement_noise`` σ_v: the controller sees x + v, v ~ N(0, σ_v²)
    per step and state. The random draws are each run's own (``SeedSequence(seed,
    spawn_key=(2,))``, :mod:`~resnet_mc.pipeline.randomness`).
    """

    kind: str = "none"
    amplitude: float | tuple[float, ...] = 0.0
    frequency: float | tuple[float, ...] = 0.0
    intensity: float = 0.0
    measurement_noise: float = 0.0
    phase: float | tuple[float, ...] = 0.0
    function: UserFunction | None = None


@dataclass(frozen=True)
class ScenarioSpec:
    """A grid point's world besides the plant: its reference and its disturbance (what a
    batch of its runs needs with the plant instance, see
    :func:`~resnet_mc.pipeline.study.inputs.kernel_inputs`)."""

    reference: Reference = field(default_factory=Reference)
    disturbance: Disturbance = field(default_factory=Disturbance)


#: The keys a study file may hold: at its top level, in an [[architecture]], in each table.
_TOP_KEYS = ("name", "description", "plant", "simulation", "controller", "cost",
             "monte_carlo", "reference", "disturbance", "sweep", "architecture", "report")
_CONTROLLER_KEYS = tuple(f.name for f in fields(Controller))
_ARCH_KEYS = ("name", "kind", "blocks", "hidden_layers", "width", "activation",
              *_CONTROLLER_KEYS)
_TABLE_KEYS = {
    "plant": ("kind", "seed", "file", "n", "bound", "module", "function", "params", "x0",
              "input_gain"),
    "simulation": ("t_final", "dt"),
    "controller": _CONTROLLER_KEYS,
    "cost": ("q", "r"),
    "monte_carlo": ("seeds", "weight_init"),
    "reference": ("kind", "offset", "amplitude", "phase", "omega_max", "omega", "module",
                  "function"),
    "disturbance": ("kind", "amplitude", "frequency", "intensity", "measurement_noise",
                    "phase", "module", "function"),
}

"""The settings of a study: one frozen dataclass per table of a study file, and its keys.

:class:`PlantSpec` (``[plant]``), :class:`Simulation` (``[simulation]``), :class:`Controller`
(``[controller]``, and an architecture's own overrides), :class:`Cost` (``[cost]``),
:class:`MonteCarlo` (``[monte_carlo]``) and :class:`Architecture` (one ``[[architecture]]``).
The ``_*_KEYS`` tuples are the keys each table of a study file may hold.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from resnet_mc.pipeline.randomness import Plant, draw_plant


@dataclass(frozen=True)
class Controller:
    """Gains and adaptation law of the controller u = ẋ_d − Φ − σ_e e − σ_s sgn(e)."""

    sigma_e: float
    sigma_s: float
    gamma: float
    adaptation: str = "gradient"
    sigma_theta: float = 0.0
    gradient_layout: str = "consistent"


@dataclass(frozen=True)
class Architecture:
    """One network of a study, with the controller it runs under.

    ``blocks``, ``hidden_layers`` and ``width`` are ``None`` for the weightless kinds
    ``"identity"`` (Φ(x) = x) and ``"none"`` (Φ ≡ 0). ``controller.gamma == 0`` is a frozen
    network: its weights stay θ̂(0).
    """

    name: str
    kind: str
    blocks: int | None
    hidden_layers: int | None
    width: int | None
    controller: Controller

    def layout_args(self) -> dict[str, int]:
        """Keyword arguments of :func:`resnet_mc.kernels.network_layout` (besides kind, n)."""
        if self.blocks is None:  # identity, none
            return {}
        return {"blocks": self.blocks, "hidden_layers": self.hidden_layers, "width": self.width}


@dataclass(frozen=True)
class PlantSpec:
    """Where the plant(s) come from: seeds ``[first, last)``, a list of seeds, or a file.

    ``seed_list`` holds the plant seeds of ``sweep.plant_seed`` when they are not one
    contiguous range (a contiguous list is stored as ``seeds``, so that it means, and hashes,
    the same as ``plant.seed = [first, last_exclusive]``).
    """

    n: int
    seeds: tuple[int, int] | None = None
    file: str | None = None
    data: Plant | None = None
    sha256: str | None = None
    seed_list: tuple[int, ...] | None = None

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
        """The plant of ``plant_seed`` (the file's plant for ``None``)."""
        if plant_seed is None:
            assert self.data is not None
            return self.data
        return draw_plant(plant_seed, self.n)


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


#: The keys a study file may hold: at its top level, in an [[architecture]], in each table.
_TOP_KEYS = ("name", "description", "plant", "simulation", "controller", "cost",
             "monte_carlo", "sweep", "architecture")
_CONTROLLER_KEYS = tuple(f.name for f in fields(Controller))
_ARCH_KEYS = ("name", "kind", "blocks", "hidden_layers", "width", *_CONTROLLER_KEYS)
_TABLE_KEYS = {
    "plant": ("seed", "file", "n"),
    "simulation": ("t_final", "dt"),
    "controller": _CONTROLLER_KEYS,
    "cost": ("q", "r"),
    "monte_carlo": ("seeds", "weight_init"),
}

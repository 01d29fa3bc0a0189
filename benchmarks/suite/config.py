"""What a pass measures: the paper's horizon, the architectures, the gains and the sizes.

The constants and dataclasses every section reads (:class:`Arch` and
:data:`PAPER_ARCHITECTURES`, the kernel timings' :class:`Controller`, a pass's
:class:`Config` with its :data:`FULL` and :data:`QUICK` sizes), and the two helpers they all
use: :func:`log` (progress on stderr) and :func:`median`.
"""

from __future__ import annotations

import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from resnet_mc.kernels import DEFAULT_LANES, NetworkLayout, network_layout

#: The repository root (the working folder of every subprocess).
ROOT = Path(__file__).resolve().parents[2]

#: The paper's horizon: T = 10 s at dt = 1e-3.
PAPER_T_FINAL = 10.0
DT = 1e-3
PAPER_STEPS = round(PAPER_T_FINAL / DT)
N_STATE = 10


@dataclass(frozen=True)
class Arch:
    """A paper architecture: a name and the arguments of ``network_layout``."""

    name: str
    kind: str
    layout: dict[str, int] = field(default_factory=dict)

    def build(self, n: int = N_STATE) -> NetworkLayout:
        return network_layout(self.kind, n, **self.layout)

    @property
    def hidden_width(self) -> int:
        """The hidden width w the batched kernel is compiled for (n for ``none``)."""
        return self.layout.get("width", N_STATE)


PAPER_ARCHITECTURES: tuple[Arch, ...] = (
    Arch("resnet", "resnet", {"blocks": 10, "hidden_layers": 1, "width": 10}),
    Arch("fully-connected", "fully-connected", {"blocks": 10, "hidden_layers": 1, "width": 10}),
    Arch("shallow-10", "shallow", {"width": 10}),
    Arch("shallow-100", "shallow", {"width": 100}),
    Arch("none", "none"),
)


@dataclass(frozen=True)
class Controller:
    """Plant and gains of the kernel timings (the paper's, except σ_e; see bench.py)."""

    plant_seed: int = 0
    dt: float = DT
    sigma_e: float = 5.0
    sigma_s: float = 2.0
    gamma: float = 1.0
    weight_init: float = 0.05

    def kwargs(self) -> dict[str, float]:
        return {"dt": self.dt, "sigma_e": self.sigma_e, "sigma_s": self.sigma_s,
                "gamma": self.gamma}


@dataclass(frozen=True)
class Config:
    """Sizes of one benchmark pass."""

    mode: str
    kernel_steps: int          # horizon of the kernel timings, in steps of dt
    per_run_runs: int          # runs per call of the per-run kernel
    batched_runs: int          # runs per call of the batched kernel (a multiple of each L)
    lanes: tuple[int, ...]     # lane sweep of the batched kernel
    naive_steps: int           # horizon of the numpy reference (one run)
    repeats: int               # repeats of every kernel timing (median)
    compile_repeats: int       # cold and warm compile probes each
    compile_all: bool          # probe every distinct batched kernel, not only the ResNet's
    mc_seeds: int              # seeds of the mc run study (issue 18's --jobs 2 / --jobs 1 ratio)
    mc_t_final: float
    mc_jobs: tuple[int, ...]
    mc_repeats: int
    memory_seeds: int          # a --jobs 2 run at more seeds: peak memory against the seeds
    first_batch_repeats: int   # mc run studies/smoke.toml: start to its first batch file
    first_batch_warmup: bool   # … after an untimed run that warms the Numba cache
    scenario_steps: int        # horizon of the scenario timings (before/after, user plant)
    scenario_repeats: int      # interleaved processes of each
    user_networks: tuple[str, ...]  # networks of the user-plant timings (suite.scenarios)
    l2_passes: int             # sweeps of the L2 streaming measurement
    dgemm_size: int
    overlap_compile: bool      # run the first cold probe beside the kernel timings (quick)
    # Every cold step on an empty Numba cache of its own (full); quick, a smoke pass whose
    # numbers mean nothing: only the first cold probe's is empty, and mc warm and the
    # user plant's cold probe reuse a filled one (each cold compile costs a test run 15-25 s).
    cold_caches: bool
    table1_seeds: int | None   # Table I end to end: seeds per architecture (None: all)
    table1_t_final: float | None  # … and horizon (None: the study's)
    table1_study_dt: bool      # … also at the study's own dt, not only at dt = DT


FULL = Config(mode="full", kernel_steps=2000, per_run_runs=8, batched_runs=128,
              lanes=(8, 16, 32, 64), naive_steps=40, repeats=3, compile_repeats=3,
              compile_all=True, mc_seeds=1024, mc_t_final=PAPER_T_FINAL, mc_jobs=(1, 2),
              mc_repeats=3, memory_seeds=4096, first_batch_repeats=5, first_batch_warmup=True,
              scenario_steps=2000, scenario_repeats=5, user_networks=("resnet", "shallow-100"),
              l2_passes=20_000,
              dgemm_size=1024, overlap_compile=False, cold_caches=True, table1_seeds=None,
              table1_t_final=None, table1_study_dt=True)
QUICK = Config(mode="quick", kernel_steps=20, per_run_runs=2, batched_runs=DEFAULT_LANES,
               lanes=(DEFAULT_LANES,), naive_steps=2, repeats=1, compile_repeats=1,
               compile_all=False, mc_seeds=8, mc_t_final=0.02, mc_jobs=(1, 2), mc_repeats=1,
               memory_seeds=32, first_batch_repeats=1, first_batch_warmup=False,
               scenario_steps=20, scenario_repeats=1, user_networks=("resnet",), l2_passes=200,
               dgemm_size=128, overlap_compile=True, cold_caches=False, table1_seeds=4,
               table1_t_final=0.02, table1_study_dt=False)


def log(message: str) -> None:
    """One progress line on stderr (stdout carries the report only)."""
    print(f"[bench] {message}", file=sys.stderr, flush=True)


def median(values: Sequence[float]) -> float:
    """The median as a plain float: the statistic of every repeated measurement."""
    return float(statistics.median(values))

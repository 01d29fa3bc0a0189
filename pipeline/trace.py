"""Re-simulating one run with its time series recorded (the report's figures, ``mc trace``).

A run is fixed by its study, architecture, plant seed and Monte Carlo seed (see
:mod:`~resnet_mc.pipeline.randomness`), so it can be re-run at any time. :func:`resimulate`
does so with recording on, through :func:`resnet_mc.kernels.simulate_trace`, in the study's
scenario (its plant, reference, disturbance and the run's own noise draws:
:func:`~resnet_mc.pipeline.study.inputs.kernel_inputs`); its per-run kernel gives the same
numbers as the batched kernel of ``mc run``, so the J it returns equals the stored J
(:func:`same_cost` is the check the report makes). :func:`trace_table` turns a
recording into the table ``mc trace`` writes as Parquet.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from resnet_mc import kernels
from resnet_mc.pipeline import storage
from resnet_mc.pipeline.randomness import initial_weights
from resnet_mc.pipeline.study import Architecture, Study
from resnet_mc.pipeline.study.inputs import kernel_inputs

#: Weights recorded by default: ten, as in the paper's weight plot.
DEFAULT_WEIGHTS = 10

#: The re-simulated J must equal the stored J to this relative difference: none. The per-run
#: and batched kernels agree bit for bit on every host (tests/kernels), so any difference is
#: a changed kernel, a damaged file or rows of another study.
COST_RTOL = 0.0


class TraceError(ValueError):
    """A run that cannot be re-simulated as asked; ``str()`` is the user's message."""


def spread_weight_indices(n_weights: int, count: int | None) -> np.ndarray:
    """``count`` weight indices spread evenly over the flat weight vector, first and last included.

    The flat vector runs matrix by matrix through the network, so evenly spaced indices
    sample every part of it (the first ten indices would all lie in the first matrix).
    ``None`` means every weight.

    Returns
    -------
    ndarray of int64, sorted, without repeats (fewer than ``count`` if P < count)
    """
    if count is None or count >= n_weights:
        return np.arange(n_weights, dtype=np.int64)
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n_weights - 1, count)).astype(np.int64))


def layout_of(study: Study, arch: Architecture) -> kernels.NetworkLayout:
    """The network layout of ``arch`` in ``study``."""
    return kernels.network_layout(arch.kind, study.plant.n, **arch.layout_args())


def check_plant_seed(study: Study, plant_seed: int | None) -> int | None:
    """``plant_seed`` if the study has it; the study's only plant for ``None``.

    Raises
    ------
    TraceError
        The study has several plants and none was named, or not this one.
    """
    seeds = study.plant.plant_seeds()
    if plant_seed is None:
        if len(seeds) > 1:
            raise TraceError(f"{study.path or study.name} has {len(seeds)} plants (plant seeds "
                             f"{seeds[0]}..{seeds[-1]}); name one with --plant-seed")
        return seeds[0]
    if plant_seed not in seeds:
        if seeds == [None]:
            source = study.plant.file or (study.plant.drift and study.plant.drift.path)
            raise TraceError(f"{study.path or study.name} takes its plant from {source}; it "
                             "has no plant seeds, drop --plant-seed")
        raise TraceError(f"--plant-seed {plant_seed}: {study.path or study.name} has plant "
                         f"seeds {seeds[0]}..{seeds[-1]}")
    return plant_seed


def resimulate(study: Study, architecture: str, seed: int, plant_seed: int | None, *,
               record_every: int = 1, weights: int | None = DEFAULT_WEIGHTS,
               weight_init: float | None = None) -> kernels.Trace:
    """Re-run one run of ``study`` with its time series recorded.

    Parameters
    ----------
    study : Study
    architecture : str
        Name of one of the study's architectures.
    seed : int
        Monte Carlo seed (initial weights), >= 0.
    plant_seed : int or None
        Plant seed (``None`` for a plant from a file); see :func:`check_plant_seed`.
    record_every : int
        Record steps 0, k, 2k, ... (k = ``record_every``).
    weights : int or None
        How many weight estimates to record (:func:`spread_weight_indices`); ``None``: all.
    weight_init : float, optional
        Half-width of the initial weights, if not the study's: the report re-simulates the
        initial weights of another study's run under this study's settings.

    Returns
    -------
    resnet_mc.kernels.Trace
    """
    arch = study.architecture(architecture)
    layout = layout_of(study, arch)
    plant = study.plant.plant(plant_seed)
    half_width = study.monte_carlo.weight_init if weight_init is None else weight_init
    theta0 = initial_weights([seed], layout.n_weights, half_width)[0]
    controller = arch.controller
    A, x0, omega, scenario = kernel_inputs(plant, study.scenario, study.simulation, [seed])
    return kernels.simulate_trace(
        layout, A, x0, omega, theta0,
        dt=study.simulation.dt, n_steps=study.simulation.n_steps,
        sigma_e=controller.sigma_e, sigma_s=controller.sigma_s, gamma=controller.gamma,
        adaptation=controller.adaptation, sigma_theta=controller.sigma_theta,
        gradient_layout=controller.gradient_layout, q=study.cost.q, r=study.cost.r,
        record_every=record_every,
        weight_indices=spread_weight_indices(layout.n_weights, weights), scenario=scenario,
        robust=controller.robust, robust_width=controller.robust_width,
        theta_bar=controller.theta_bar,
    )


def relative_difference(stored: float, resimulated: float) -> float:
    """|a - b| / |a| (0 when both are the same number or both +inf)."""
    if stored == resimulated:
        return 0.0
    if not (math.isfinite(stored) and math.isfinite(resimulated)):
        return math.inf
    return abs(stored - resimulated) / max(abs(stored), np.finfo(float).tiny)


def same_cost(stored: float, resimulated: float) -> bool:
    """Whether a re-simulated J (or time of divergence) reproduces the stored one, bit for
    bit (:data:`COST_RTOL`)."""
    return relative_difference(stored, resimulated) <= COST_RTOL


def trace_columns(n: int, weight_indices: np.ndarray, disturbed: bool = False) -> list[str]:
    """Column names of a trace table: t, the three norms, e_i, x_i, x_d_i, theta_k, then the
    plant's input u_i, the control law's v_i (u = g⁻¹ v with an input gain, else v = u) and,
    where the study has a disturbance, d_i."""
    return (["t", "e_norm", "f_tilde_norm", "u_norm"]
            + [f"e_{i}" for i in range(n)] + [f"x_{i}" for i in range(n)]
            + [f"x_d_{i}" for i in range(n)] + [f"theta_{k}" for k in weight_indices]
            + [f"u_{i}" for i in range(n)] + [f"v_{i}" for i in range(n)]
            + ([f"d_{i}" for i in range(n)] if disturbed else []))


def trace_table(study: Study, architecture: str, seed: int, plant_seed: int | None,
                trace: kernels.Trace) -> pa.Table:
    """The recording as a table, one row per recorded step (see :func:`trace_columns`).

    ``theta_k`` is the estimate of weight ``k`` of the flat weight vector. The file metadata
    (key ``resnet_mc.trace``, JSON) holds the study, its hash, the run and its metrics.
    """
    n = study.plant.n
    disturbed = study.disturbance.kind != "none"
    data = [trace.t, trace.e_norm, trace.f_tilde_norm, trace.u_norm,
            *trace.e.T, *trace.x.T, *trace.x_d.T, *trace.weights.T, *trace.u.T, *trace.v.T,
            *(trace.d.T if disturbed else ())]
    names = trace_columns(n, trace.weight_indices, disturbed)
    metrics = {k: (v[0].item() if hasattr(v[0], "item") else v[0])
               for k, v in trace.metrics._asdict().items()}
    meta = {
        "study": study.name, "study_hash": study.hash, "architecture": architecture,
        "plant_seed": plant_seed, "seed": seed, "dt": study.simulation.dt,
        "t_final": study.simulation.t_final,
        "weight_indices": [int(k) for k in trace.weight_indices],
        "metrics": {k: (None if isinstance(v, float) and math.isinf(v) else v)
                    for k, v in metrics.items()},
        "version": storage.package_version(),
    }
    table = pa.table([pa.array(np.ascontiguousarray(c), type=pa.float64()) for c in data],
                     names=names)
    return table.replace_schema_metadata({b"resnet_mc.trace": json.dumps(meta).encode(),
                                          storage.META_STUDY_TOML: study.text.encode()})


def write_trace(table: pa.Table, path: Path) -> Path:
    """Write a trace table as Parquet (the folder is created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="zstd")
    return path

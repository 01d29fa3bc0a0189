"""Study files: reading, validating and describing a Monte Carlo study.

One module per part: :mod:`~resnet_mc.pipeline.study.parse` reads and validates a study
file, :mod:`~resnet_mc.pipeline.study.model` holds the :class:`Study` (grid points, canonical
form, hash), :mod:`~resnet_mc.pipeline.study.settings` its per-table settings,
:mod:`~resnet_mc.pipeline.study.sweep` the ``[sweep]`` table,
:mod:`~resnet_mc.pipeline.study.changes` what differs between two versions of a study, and
:mod:`~resnet_mc.pipeline.study.errors` and :mod:`~resnet_mc.pipeline.study.toml_table` the
errors and the typed table reader of validation. A scenario's parts:
:mod:`~resnet_mc.pipeline.study.plants` (``[plant]``), :mod:`~resnet_mc.pipeline.study.scenario`
(``[reference]``, ``[disturbance]``, activations), :mod:`~resnet_mc.pipeline.study.user_code`
(a user's Python module) and :mod:`~resnet_mc.pipeline.study.inputs` (what the kernels
get). This module re-exports the public names, and the kernels' vocabulary a study file is
checked against.
"""

from resnet_mc.kernels.vocabulary import ADAPTATION_LAWS, GRADIENT_LAYOUTS, NETWORK_KINDS
from resnet_mc.pipeline.study.changes import describe_changes
from resnet_mc.pipeline.study.errors import StudyError
from resnet_mc.pipeline.study.model import GridPoint, Study
from resnet_mc.pipeline.study.parse import load_study, parse_study
from resnet_mc.pipeline.study.settings import (
    DISTURBANCE_KINDS,
    PLANT_KINDS,
    REFERENCE_KINDS,
    Architecture,
    Controller,
    Cost,
    Disturbance,
    MonteCarlo,
    PlantSpec,
    Reference,
    ScenarioSpec,
    Simulation,
)
from resnet_mc.pipeline.study.sweep import (
    PARAMETER_COLUMNS,
    SCENARIO_SWEEPABLE,
    SWEEPABLE,
    Sweep,
    scenario_columns,
)

__all__ = [
    "ADAPTATION_LAWS", "DISTURBANCE_KINDS", "GRADIENT_LAYOUTS", "NETWORK_KINDS",
    "PARAMETER_COLUMNS", "PLANT_KINDS", "REFERENCE_KINDS", "SCENARIO_SWEEPABLE", "SWEEPABLE",
    "Architecture", "Controller", "Cost", "Disturbance", "GridPoint", "MonteCarlo",
    "PlantSpec", "Reference", "ScenarioSpec", "Simulation", "Study", "StudyError", "Sweep",
    "describe_changes", "load_study", "parse_study", "scenario_columns",
]

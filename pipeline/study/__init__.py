"""Study files: reading, validating and describing a Monte Carlo study.

One module per part: :mod:`~resnet_mc.pipeline.study.parse` reads and validates a study
file, :mod:`~resnet_mc.pipeline.study.model` holds the :class:`Study` (grid points, canonical
form, hash), :mod:`~resnet_mc.pipeline.study.settings` its per-table settings,
:mod:`~resnet_mc.pipeline.study.sweep` the ``[sweep]`` table,
:mod:`~resnet_mc.pipeline.study.changes` what differs between two versions of a study, and
:mod:`~resnet_mc.pipeline.study.errors` and :mod:`~resnet_mc.pipeline.study.toml_table` the
errors and the typed table reader of validation. This module re-exports the public names,
and the kernels' vocabulary a study file is checked against.
"""

from resnet_mc.kernels.vocabulary import ADAPTATION_LAWS, GRADIENT_LAYOUTS, NETWORK_KINDS
from resnet_mc.pipeline.study.changes import describe_changes
from resnet_mc.pipeline.study.errors import StudyError
from resnet_mc.pipeline.study.model import GridPoint, Study
from resnet_mc.pipeline.study.parse import load_study, parse_study
from resnet_mc.pipeline.study.settings import (
    Architecture,
    Controller,
    Cost,
    MonteCarlo,
    PlantSpec,
    Simulation,
)
from resnet_mc.pipeline.study.sweep import PARAMETER_COLUMNS, SWEEPABLE, Sweep

__all__ = [
    "ADAPTATION_LAWS", "GRADIENT_LAYOUTS", "NETWORK_KINDS", "PARAMETER_COLUMNS", "SWEEPABLE",
    "Architecture", "Controller", "Cost", "GridPoint", "MonteCarlo", "PlantSpec", "Simulation",
    "Study", "StudyError", "Sweep", "describe_changes", "load_study", "parse_study",
]

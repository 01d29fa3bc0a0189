"""Study files: the package that reads, validates and describes a Monte Carlo study.

Everything lives in :mod:`~resnet_mc.pipeline.study.model` for now; this module re-exports
the names the rest of the pipeline and the tests import from ``resnet_mc.pipeline.study``.
"""

from resnet_mc.pipeline.study.model import (
    ADAPTATION_LAWS,
    GRADIENT_LAYOUTS,
    NETWORK_KINDS,
    PARAMETER_COLUMNS,
    SWEEPABLE,
    Architecture,
    Controller,
    Cost,
    GridPoint,
    MonteCarlo,
    PlantSpec,
    Simulation,
    Study,
    StudyError,
    Sweep,
    describe_changes,
    load_study,
    parse_study,
)

__all__ = [
    "ADAPTATION_LAWS", "GRADIENT_LAYOUTS", "NETWORK_KINDS", "PARAMETER_COLUMNS", "SWEEPABLE",
    "Architecture", "Controller", "Cost", "GridPoint", "MonteCarlo", "PlantSpec", "Simulation",
    "Study", "StudyError", "Sweep", "describe_changes", "load_study", "parse_study",
]

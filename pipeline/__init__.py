"""The Monte Carlo pipeline: study files, batches over all cores, Parquet results, reports.

One module or package per stage: :mod:`~resnet_mc.pipeline.study` (study files),
:mod:`~resnet_mc.pipeline.randomness` (every random draw), :mod:`~resnet_mc.pipeline.storage`
(Parquet schema, atomic batch files, manifest), :mod:`~resnet_mc.pipeline.runner` (batches
with joblib, resume), :mod:`~resnet_mc.pipeline.progress` (the live display, ``mc status``),
:mod:`~resnet_mc.pipeline.backends` (loky, Dask, Ray), :mod:`~resnet_mc.pipeline.report`
(``mc report``), :mod:`~resnet_mc.pipeline.trace` (one run's time series) and
:mod:`~resnet_mc.pipeline.cli` (the ``mc`` command).
``__version__`` is the installed distribution's version (``resnet-mc``).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("resnet-mc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

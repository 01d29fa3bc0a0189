"""The Monte Carlo pipeline: study files, batches over all cores, Parquet results, reports.

One module per stage: :mod:`~resnet_mc.pipeline.study` (study files),
:mod:`~resnet_mc.pipeline.randomness` (every random draw), :mod:`~resnet_mc.pipeline.storage`
(Parquet schema, atomic batch files, manifest), :mod:`~resnet_mc.pipeline.runner` (batches
with joblib, resume, progress) and :mod:`~resnet_mc.pipeline.cli` (the ``mc`` command).
``__version__`` is the installed distribution's version (``resnet-mc``).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("resnet-mc")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

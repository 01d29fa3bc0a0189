"""The Monte Carlo pipeline: study files, batches over all cores, Parquet results.

One module per stage: :mod:`~resnet_mc.pipeline.study` (study files),
:mod:`~resnet_mc.pipeline.randomness` (every random draw), :mod:`~resnet_mc.pipeline.storage`
(Parquet schema, atomic batch files, manifest), :mod:`~resnet_mc.pipeline.runner` (batches
with joblib, resume, progress) and :mod:`~resnet_mc.pipeline.cli` (the ``mc`` command).
"""

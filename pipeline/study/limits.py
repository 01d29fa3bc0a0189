"""How large a study may be: the size limits that validation holds every study file to.

A study file can ask for more than one machine can hold or finish: a plant of a million
states, a run of 10³⁰⁰ steps, a network of a billion weights, 10¹⁸ seeds. Each limit here
turns such a request into a :class:`~resnet_mc.pipeline.study.errors.StudyError` naming the
key, instead of a ``MemoryError`` or an overflow deep inside the runner or the kernels. Each
is far above what the shipped studies use (n = 10, 20,000 steps, 2,000 weights, 100,000 runs).
"""

from __future__ import annotations

#: The largest seed (Monte Carlo or plant): the ``seed`` and ``plant_seed`` columns are int64.
MAX_SEED = 2**63 - 1

#: The largest state dimension: the plant's A is n x 6n.
MAX_N = 1000

#: The most Euler steps (``t_final / dt``) of one run.
MAX_STEPS = 10**8

#: The most weights of one network; a width, a block count or a layer count above it alone
#: is refused before the network's layout is built.
MAX_WEIGHTS = 10**6

#: The most grid points of a ``[sweep]`` (each is validated as a study of its own).
MAX_GRID_POINTS = 10**4

#: The most runs (grid points x architectures x plant draws x seeds) of one study.
MAX_RUNS = 10**7

#: The most noise draws (n x t_final / dt) per run of a white-noise disturbance or of the
#: measurement noise: a batch holds its runs' draws (8 MB per run at this limit).
MAX_NOISE_VALUES = 10**6

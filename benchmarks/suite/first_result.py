"""The first-result section: how long a new user waits for a first result, cold and warm.

Issue 29's figures, each the time from ``mc run``'s start to its first batch file on disk
(:func:`.first_batch.time_first_batch`), in this order, each tree with its own Numba cache
folder (``NUMBA_CACHE_DIR``), empty at the start:

1. *cold*: ``mc run FIRST --seeds 0:1`` of a small study (n = 3, a 4-block ResNet of width
   3, a shallow net of 4 and ``none``, 1 s at dt = 1e-3), nothing cached: it compiles its
   kernels. Target: within 20 s on a quiet machine (stated beside the load average here);
2. *the whole study*, ``mc run FIRST`` into the same results (the other 63 seeds): compiles
   nothing (target: 0 new cache entries);
3. *warm*: ``mc run FIRST --seeds 0:1`` into fresh results, every kernel cached;
4. *a new plant of cached shapes*: the same networks on a user's plant (Lorenz,
   ``studies/plants/lorenz.py``, n = 3), ``--seeds 0:1``: only its callback is new (target:
   within 3× of the same batch run again, warm, 5.);
6. *smoke's first batch*: ``mc run studies/smoke.toml`` without ``--jobs``, warm (an untimed
   run first), the median of ``first_batch_repeats`` runs (a quick pass: one). Target:
   within 1.0 s.

New cache entries are the ``*.nbc`` files the step added to the cache folder. With
``--baseline CHECKOUT`` the baseline's ``mc`` runs the same steps with a cache folder of
its own, step by step beside this tree's (the order of the trees alternating). A quick
pass runs every step on the usual cache: its numbers mean nothing.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .config import ROOT, Config, log, median
from .environment import package_of
from .first_batch import time_first_batch
from .machine import git_revision, load_average
from .tables import fmt, md_table

SMOKE = ROOT / "studies" / "smoke.toml"
LORENZ = ROOT / "studies" / "plants" / "lorenz.py"
NETWORKS = """
[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 64
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 4
width = 3

[[architecture]]
name = "shallow-4"
kind = "shallow"
width = 4

[[architecture]]
name = "none"
kind = "none"
"""
FIRST_STUDY = 'name = "first"\n\n[plant]\nseed = 0\nn = 3\n' + NETWORKS
USER_STUDY = f"""name = "first-user"

[plant]
kind = "python"
module = "{LORENZ}"
function = "drift"
params = {{ sigma = 10.0, rho = 28.0, beta = 2.6666666666666665 }}
x0 = [0.0, 1.0, 0.0]

[reference]
offset = [0.0, 0.0, 25.0]
amplitude = 5.0
omega = [1.0, 1.0, 2.0]
""" + NETWORKS
COLD_TARGET_S = 20.0
NEW_PLANT_RATIO = 3.0
SMOKE_TARGET_S = 1.0
STEPS = ("cold", "whole", "warm", "new-plant", "new-plant-again", "smoke")


@dataclass
class Step:
    first_batch_s: float
    total_s: float
    new_entries: int


@dataclass
class FirstResult:
    load_before: str
    steps: dict[str, Step] = field(default_factory=dict)
    baseline: str | None = None
    baseline_steps: dict[str, Step] = field(default_factory=dict)
    load_after: str = ""

    def ratio(self, steps: dict[str, Step], a: str, b: str) -> float | None:
        if a in steps and b in steps and steps[b].first_batch_s > 0:
            return steps[a].first_batch_s / steps[b].first_batch_s
        return None


def _entries(cache: Path) -> int:
    return sum(1 for _ in cache.rglob("*.nbc"))


def _steps(folder: Path, cache: Path, package: Path | None, quick: bool, repeats: int = 1
           ) -> list[tuple[str, Callable[[], Step]]]:
    first, user = folder / "first.toml", folder / "first-user.toml"
    first.write_text(FIRST_STUDY)
    user.write_text(USER_STUDY)
    # A quick pass (a smoke test of the section) keeps the usual cache: the study's shapes
    # are those of the pipeline tests' tiny study, compiled there already.
    env = {} if quick else {"NUMBA_CACHE_DIR": str(cache)}
    one = ("--seeds", "0:1")

    def step(study: Path, results: str, extra: tuple[str, ...] = ()) -> Callable[[], Step]:
        def run() -> Step:
            before = _entries(cache)
            timed = time_first_batch(study, folder / results, None, package=package,
                                     extra=(*extra, "--quiet"), env_extra=env)
            return Step(timed.seconds, timed.total_s, _entries(cache) - before)
        return run

    def smoke() -> Step:
        """The median of ``repeats`` first batches (about 1 s each: one would be noise)."""
        time_first_batch(SMOKE, folder / "smoke-warm-up", None, package=package,
                         env_extra=env)
        runs = [step(SMOKE, f"smoke-{i}")() for i in range(repeats)]
        return Step(median([r.first_batch_s for r in runs]), median([r.total_s for r in runs]),
                    sum(r.new_entries for r in runs))

    steps = [("cold", step(first, "first", one)), ("whole", step(first, "first")),
             ("warm", step(first, "warm", one)),
             ("new-plant", step(user, "user", one)),
             ("new-plant-again", step(user, "user-again", one)), ("smoke", smoke)]
    return steps


def measure_first_result(config: Config, baseline: Path | None = None) -> FirstResult:
    """The steps in order, each tree's beside the other's, each tree on its own empty cache."""
    result = FirstResult(load_average())
    with tempfile.TemporaryDirectory(prefix="resnet-mc-bench-first-result-") as tmp:
        root = Path(tmp)
        trees = [(result.steps, None, root / "this")]
        if baseline is not None:
            result.baseline = git_revision(baseline)
            trees.append((result.baseline_steps, package_of(baseline, root / "pkg"),
                          root / "baseline"))
        plans = []
        for found, package, folder in trees:
            (folder / "cache").mkdir(parents=True)
            plans.append((found, _steps(folder, folder / "cache", package,
                                        config.mode == "quick", config.first_batch_repeats)))
        for index in range(len(plans[0][1])):
            order = plans if index % 2 == 0 else plans[::-1]
            for found, steps in order:
                name, run = steps[index]
                tree = "baseline" if found is result.baseline_steps else "this tree"
                log(f"first result: {name} ({tree})")
                found[name] = run()
    result.load_after = load_average()
    return result


def markdown(result: FirstResult) -> str:
    """The section: each step's first batch, whole command and new cache entries, targets."""
    def cells(steps: dict[str, Step], name: str) -> list[str]:
        s = steps.get(name)
        return ["", "", ""] if s is None else [fmt(s.first_batch_s), fmt(s.total_s),
                                               str(s.new_entries)]

    targets = {
        "cold": f"≤ {COLD_TARGET_S:.0f} s (quiet machine)",
        "whole": "0 new entries",
        "warm": "stated",
        "new-plant": f"≤ {NEW_PLANT_RATIO:.0f}× the same batch again",
        "new-plant-again": "stated",
        "smoke": f"≤ {SMOKE_TARGET_S:.1f} s",
    }
    labels = {
        "cold": "cold, `--seeds 0:1` (empty cache)",
        "whole": "… then the whole study (63 seeds more)",
        "warm": "warm, `--seeds 0:1`, fresh results",
        "new-plant": "a new plant (Lorenz) of cached shapes, `--seeds 0:1`",
        "new-plant-again": "… the same batch again",
        "smoke": "smoke without `--jobs`, warm (median of the repeats)",
    }
    headers = ["step", "first batch s", "command s", "new cache entries"]
    if result.baseline:
        headers += [f"baseline ({result.baseline}) first batch s", "command s", "entries"]
    headers.append("target")
    rows = []
    for name in STEPS:
        if name not in result.steps:
            continue
        row = [labels[name], *cells(result.steps, name)]
        if result.baseline:
            row += cells(result.baseline_steps, name)
        rows.append([*row, targets[name]])
    lines = ["## First result: cold, warm, a new plant, seeds 0:1 then the whole study",
             "",
             "Each step is `mc run` from its start to its first batch file (and to its end), "
             "each tree on a Numba cache folder of its own, empty at the start; the study: "
             "n = 3, a 4-block ResNet of width 3, shallow-4 and `none`, 1 s, 64 seeds "
             f"(load average {result.load_before} before, {result.load_after} after).",
             "", md_table(headers, rows)]
    for label, steps in (("this tree", result.steps), ("baseline", result.baseline_steps)):
        cold, plant = (result.ratio(steps, "cold", "warm"),
                       result.ratio(steps, "new-plant", "new-plant-again"))
        if cold is not None:
            more = "" if plant is None else \
                f"; the new plant's first batch {plant:.1f}× its warm one (target ≤ 3×)"
            lines += ["", f"{label}: cold / warm first batch {cold:.1f}×{more}."]
    return "\n".join(lines) + "\n"

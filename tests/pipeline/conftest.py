"""Shared helpers: small study files and the real ``mc`` command in a subprocess."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from resnet_mc.pipeline.storage import ResultsDir, read_runs

#: A study small enough to run in about a second: n = 3, 0.3 s horizon, 6 seeds.
TINY_STUDY = """\
name = "tiny"
description = "pipeline tests"

[plant]
seed = 3
n = 3

[simulation]
t_final = 0.3
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 6
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 2
width = 3

[[architecture]]
name = "shallow-4"
kind = "shallow"
width = 4

[[architecture]]
name = "none"
kind = "none"
"""

#: Long enough to be interrupted: the paper's ResNet over 20 s, run in batches of 2 seeds
#: (a dozen of them, each a full pass of the batched kernel's lanes, ≈ 0.4 s on a quiet
#: core); `none` diverges at these gains, quickly. At 5 s the whole run could end before a
#: signal sent after the second batch file was handled.
SLOW_STUDY = """\
name = "slow"

[plant]
seed = 0
n = 10

[simulation]
t_final = 20.0
dt = 1e-3

[controller]
sigma_e = 2.0
sigma_s = 2.0
gamma = 1.0

[monte_carlo]
seeds = 24
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 10
width = 10

[[architecture]]
name = "none"
kind = "none"
"""

#: Columns that legitimately differ between two runs of the same study.
VOLATILE = ["wall_s", "created_at"]


def mc_command() -> list[str]:
    """The installed ``mc`` console script of this interpreter's environment."""
    script = shutil.which("mc", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.fail("the mc console script is not installed; run pip install -e '.[test]'")
    return [script]


def run_mc(*args: str | Path, cwd: Path | None = None,
           timeout: float = 900) -> subprocess.CompletedProcess[str]:
    """Run ``mc ARGS`` to completion and capture its output. The time-out only ends a hung
    command: under load (two test processes on two busy cores) a first compile took over
    the 120 s it was."""
    return subprocess.run([*mc_command(), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=_env())


def start_mc(*args: str | Path) -> subprocess.Popen[str]:
    """Start ``mc ARGS`` in the background (for interruption tests).

    SIGINT is reset to its default in the child: a test suite started as a background job
    (``cmd &``) inherits SIGINT ignored, and so would mc, which then could not be
    interrupted the way a user at a terminal interrupts it.
    """
    return subprocess.Popen([*mc_command(), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(),
                            preexec_fn=_default_sigint)


#: Runs mc's CLI in this interpreter on argv[2:], then prints its exit code and which of the
#: modules named in argv[1] (comma-separated) it loaded.
_LOADED_PROBE = """\
import sys
from resnet_mc.pipeline.cli import app
modules = sys.argv.pop(1).split(",")
try:
    app(prog_name="mc")
except SystemExit as end:
    print(end.code, *sorted(m for m in modules if m in sys.modules))
"""


def loaded_by_mc(modules: list[str], *args: str | Path) -> tuple[int, list[str]]:
    """``mc ARGS`` in a fresh interpreter: its exit code, and which of ``modules`` it
    imported."""
    done = subprocess.run([sys.executable, "-c", _LOADED_PROBE, ",".join(modules),
                           *map(str, args)], capture_output=True, text=True, timeout=300,
                          env=_env(), check=False)
    code, *loaded = done.stdout.strip().splitlines()[-1].split()
    return int(code), loaded


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["COLUMNS"] = "200"  # keep messages on one line for the assertions
    return env


def rows(results: Path, study: str) -> pd.DataFrame:
    """Stored rows of ``study``, sorted by run, without the volatile columns."""
    frame = read_runs(ResultsDir.of(results, study)).to_pandas()
    frame["architecture"] = frame["architecture"].astype(str)
    keys = ["architecture", "plant_seed", "seed"]
    return frame.drop(columns=VOLATILE).sort_values(keys).reset_index(drop=True)


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    """The tiny study as a file."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_STUDY)
    return path

"""Shared helpers of the report tests: small studies and the real ``mc`` command.

The session fixtures (``smoke``, ``emod``, ``plants``, ``sweep``, ``ablation``) run and report
a study once per test process; ``make test`` runs every test file that uses one of them in
the same process (tests/conftest.py), so that each is built once per suite. A test that would
change one of their folders works on a copy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from resnet_mc.pipeline.cli import app

from .decomposition_naive import STUDY as ABLATION_STUDY

STUDIES = Path(__file__).resolve().parents[3] / "studies"

#: The networks of PLANTS_STUDY and SWEEP_STUDY: the paper's three kinds, small, and none.
NETWORKS = """\
[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4

[[architecture]]
name = "fully-connected"
kind = "fully-connected"
blocks = 3
width = 4

[[architecture]]
name = "shallow-8"
kind = "shallow"
width = 8

[[architecture]]
name = "none"
kind = "none"
"""

#: Three plant draws of a small loop with a weak feedback gain and no sliding-mode term, so
#: that the robust controller alone (and with it the fully-connected net, whose output is
#: nearly zero) diverges in every run on plants 3 and 4, and finishes on plant 5.
PLANTS_STUDY = """\
name = "plants"

[plant]
seed = [3, 6]
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_e = 0.5
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 4
weight_init = 0.05

""" + NETWORKS

#: The smoke study's ResNet under e-modification (the paper's e-mod settings).
EMOD_STUDY = """\
name = "smoke-emod"

[plant]
seed = 0
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_e = 20.0
sigma_s = 0.0
gamma = 1.0
adaptation = "e-mod"
sigma_theta = 1.0

[monte_carlo]
seeds = 8
weight_init = 0.05

[[architecture]]
name = "resnet"
kind = "resnet"
blocks = 3
width = 4
"""


#: 2 gains x 2 plant draws x 3 seeds x 4 architectures = 48 runs, a few seconds. With no
#: sliding-mode term and wide initial weights, at sigma_e = 0.8 the fully-connected DNN
#: (whose output is nearly zero) and the robust controller alone diverge in every run on
#: plant 23 and finish on plant 22, the shallow net diverges in 2 of its 3 runs on plant 23
#: (its median run diverged, its best did not); at sigma_e = 5 every run finishes.
SWEEP_STUDY = """\
name = "tiny-sweep"
description = "sensitivity report test"

[plant]
n = 4

[simulation]
t_final = 1.0
dt = 1e-3

[controller]
sigma_s = 0.0
gamma = 1.0

[monte_carlo]
seeds = 3
weight_init = 0.3

[sweep]
sigma_e = [0.8, 5.0]
plant_seed = [22, 23]

""" + NETWORKS + """
[report]                # a sweep of the paper's settings: its claim is quoted
reference = "paper-table1"
"""


def run_mc(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the installed ``mc ARGS`` to completion and capture its output."""
    script = shutil.which("mc", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.fail("the mc console script is not installed; run pip install -e '.[test]'")
    env = dict(os.environ, COLUMNS="200")
    return subprocess.run([script, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


@dataclass
class Invoked:
    """What an in-process ``mc`` call returned (as :func:`run_mc`'s result reads)."""

    returncode: int
    stdout: str
    stderr: str


def invoke(*args: str | Path) -> Invoked:
    """``mc ARGS`` in this process (typer's runner): the same CLI without a start-up."""
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "200"})
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return Invoked(result.exit_code, result.stdout, result.stderr)


def run_ok(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """``mc ARGS``, which must succeed."""
    done = run_mc(*args)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


@pytest.fixture(scope="session")
def smoke(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """The smoke study run and reported: (study file, results root, mc report's output)."""
    results = tmp_path_factory.mktemp("smoke") / "results"
    study = STUDIES / "smoke.toml"
    run_ok("run", study, "--results", results, "--jobs", "1", "--quiet")
    return study, results, run_ok("report", study, "--results", results)


@pytest.fixture(scope="session")
def emod(smoke, tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """The e-mod variant of smoke, reported with the smoke study's best ResNet weights."""
    smoke_study, results, _ = smoke
    study = tmp_path_factory.mktemp("emod") / "smoke-emod.toml"
    study.write_text(EMOD_STUDY)
    run_ok("run", study, "--results", results, "--jobs", "1", "--quiet")
    return study, results, run_ok("report", study, "--results", results,
                                  "--weights-from", smoke_study)


@pytest.fixture(scope="session")
def plants(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """The three-plant study run and reported."""
    folder = tmp_path_factory.mktemp("plants")
    study = folder / "plants.toml"
    study.write_text(PLANTS_STUDY)
    results = folder / "results"
    run_ok("run", study, "--results", results, "--jobs", "1", "--quiet")
    return study, results, run_ok("report", study, "--results", results)


@pytest.fixture(scope="session")
def sweep(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """The tiny sweep (2 gains x 2 plant draws x 3 seeds x 4 networks) run and reported."""
    folder = tmp_path_factory.mktemp("sweep")
    study = folder / "tiny-sweep.toml"
    study.write_text(SWEEP_STUDY)
    results = folder / "results"
    run_ok("run", study, "--results", results, "--jobs", "1", "--quiet")
    return study, results, run_ok("report", study, "--results", results)


@pytest.fixture(scope="session")
def ablation(tmp_path_factory) -> tuple[Path, Path, Invoked]:
    """The tiny ablation sweep (identity and the frozen ResNet beside the paper's nets; its
    report has the decomposition) run and reported in this process."""
    folder = tmp_path_factory.mktemp("ablation")
    study = folder / "tiny-ablation.toml"
    study.write_text(ABLATION_STUDY)
    results = folder / "results"
    done = invoke("run", study, "--results", results, "--jobs", "1", "--quiet")
    assert done.returncode == 0, done.stdout + done.stderr
    done = invoke("report", study, "--results", results)
    assert done.returncode == 0, done.stdout + done.stderr
    return study, results, done


def check_figures(folder: Path, stems) -> None:
    """Each figure ``stem`` is a non-blank PNG of the house size, a PDF and an SVG beside it."""
    import numpy as np
    from PIL import Image

    from resnet_mc.pipeline.report import figures

    for stem in stems:
        png, pdf = folder / f"{stem}.png", folder / f"{stem}.pdf"
        with Image.open(png) as image:
            assert image.format == "PNG" and image.size == figures.pixel_size(), stem
            assert len(np.unique(np.asarray(image.convert("L")))) > 10, f"{stem} looks blank"
        assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 5000, stem
        svg = folder / f"{stem}.svg"
        assert b"<svg" in svg.read_bytes()[:2000] and svg.stat().st_size > 5000, stem

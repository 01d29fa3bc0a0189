"""What ``make venv`` installs: the wheel, and the kernels it compiles into Numba's cache.

The built wheel: kernels/ and pipeline/ install as resnet_mc.kernels and resnet_mc.pipeline.
Builds the wheel from the checkout, installs it with no dependencies into a fresh venv whose
dependencies come from the test venv's site-packages (added as a plain path, so the editable
install's finder there is not loaded), and runs ``mc --help`` and the package data from it.
The ``mc warm`` that ``make venv`` runs (read from ``make -n``) must cover the kernels of the
README's first look.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from resnet_mc.pipeline.commands.warm import kernels_of, studies_to_warm
from resnet_mc.pipeline.study import load_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                    "--no-build-isolation", "--quiet", "-w", str(out)],
                   check=True, capture_output=True, text=True, timeout=300)
    [built] = out.glob("resnet_mc-*.whl")
    return built


def test_the_wheel_holds_every_module_under_the_resnet_mc_name(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("kernels", "pipeline"):
        sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*.py")
                   if "__pycache__" not in p.parts}
        assert sources, folder
        missing = {s for s in sources if f"resnet_mc/{s}" not in names}
        assert not missing, f"not in the wheel (add the subpackage to pyproject.toml): {missing}"
    tops = {n.split("/")[0] for n in names if not n.startswith("resnet_mc-")}
    assert tops == {"resnet_mc"}, tops  # no generic top-level name in site-packages
    assert "resnet_mc/__init__.py" not in names  # a namespace: kernels and pipeline only
    assert {"resnet_mc/pipeline/report/paper_reference.toml", "resnet_mc/pipeline/py.typed",
            "resnet_mc/kernels/py.typed"} <= names


def test_mc_runs_from_the_wheel_in_a_fresh_venv(wheel, tmp_path):
    fresh = tmp_path / "fresh"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(fresh)], check=True,
                   timeout=120)
    python = fresh / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install",
                    "--no-deps", "--quiet", str(wheel)], check=True, capture_output=True,
                   text=True, timeout=300)
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # numpy, numba, ... from the test venv; a path line, so its .pth files stay unread.
    (site / "zz-test-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    helped = subprocess.run([str(fresh / "bin" / "mc"), "--help"], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=120)
    assert helped.returncode == 0, helped.stderr
    assert "Usage: mc" in helped.stdout and "run" in helped.stdout

    code = ("import importlib.resources as r, resnet_mc.kernels as k, resnet_mc.pipeline as p\n"
            "print(k.__file__); print(p.__file__); print(p.__version__)\n"
            "print(len((r.files('resnet_mc.pipeline.report') / 'paper_reference.toml')"
            ".read_text()))\n")
    done = subprocess.run([str(python), "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120, check=True)
    kernels_file, pipeline_file, version, reference_chars = done.stdout.split()
    assert Path(kernels_file).is_relative_to(site) and Path(pipeline_file).is_relative_to(site)
    assert version != "0.0.0+unknown" and int(reference_chars) > 0


def _make_venv_warm_args() -> list[str]:
    """The arguments of the ``mc warm`` that ``make venv`` runs, as make expands them."""
    plan = subprocess.run(["make", "-n", "-B", "venv"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, check=True).stdout
    [line] = [line for line in plan.splitlines() if "mc warm" in line]
    words = shlex.split(line)
    return words[words.index("warm") + 1:]


def test_make_venv_warms_the_kernels_of_the_readmes_first_look(monkeypatch):
    """The README's first look, ``mc run studies/smoke.toml``, loads every kernel it calls
    from the cache that ``make venv`` filled, instead of compiling them (87 s once)."""
    args = _make_venv_warm_args()
    named = [Path(a) for i, a in enumerate(args)
             if not a.startswith("-") and args[i - 1] not in ("--jobs", "-j")]
    monkeypatch.chdir(ROOT)  # make runs it in the project folder: relative study paths
    warmed = {k.key for k in kernels_of([load_study(p) for p in studies_to_warm(named)])}
    smoke = {k.key for k in kernels_of([load_study(ROOT / "studies" / "smoke.toml")])}
    assert smoke, "smoke needs no kernel?"
    missing = sorted(k.describe() for k in smoke - warmed)
    assert not missing, f"make venv's mc warm ({' '.join(args)}) leaves out: {missing}"

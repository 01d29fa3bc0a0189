"""Compile time: the first call of each kernel in a fresh process, cold, cached and installed.

:func:`compile_targets` picks one probe target per distinct compiled kernel;
:class:`CompileProbe` runs ``benchmarks/compile_probe.py`` in a subprocess with its own
``NUMBA_CACHE_DIR``; :class:`CompileBench` runs the cold probes (each on an empty cache: they
compile), the warm ones (on a populated cache: they load), the first cold one possibly beside
other work, and then the install: ``mc warm --jobs 2`` on an empty cache, as ``make venv``
runs it (:func:`install_command`; its wall time is the cost an install pays once), again on
that cache, and the probes on the cache it filled (``installed_s``: what a first ``mc run``
after ``make venv`` pays).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from resnet_mc.kernels import DEFAULT_LANES

from .config import N_STATE, ROOT, Arch, log
from .environment import CALLER_ENV
from .mc import MC_STUDY, mc_command

PROBE_PATH = Path(__file__).resolve().parents[1] / "compile_probe.py"

#: ``make venv``'s ``mc warm --jobs $(JOBS)`` on a two-core machine.
INSTALL_JOBS = 2
#: ``mc warm``'s summary line: how many kernels, of how many studies.
WARM_SUMMARY = re.compile(r"mc warm: (\d+) kernels? of (\d+) stud")


@dataclass
class CompileResult:
    """First-call seconds of one kernel (or of the import) in fresh processes."""

    label: str
    cold_s: list[float] = field(default_factory=list)
    warm_s: list[float] = field(default_factory=list)
    #: In a fresh process on the cache that ``mc warm`` filled (a kernel's rows only).
    installed_s: list[float] = field(default_factory=list)


def compile_targets(archs: Sequence[Arch], every_kernel: bool) -> list[dict[str, Any]]:
    """One target per distinct batched kernel (n, w, L = DEFAULT_LANES), then the per-run one.

    Architectures with the same hidden width share a batched kernel; the per-run kernel is
    one for every layout. Without ``every_kernel`` (quick) only the first batched kernel, the
    pipeline's for the ResNet, is probed.
    """
    groups: dict[int, list[Arch]] = {}
    for arch in archs:
        groups.setdefault(arch.hidden_width, []).append(arch)
    targets = []
    for width, members in groups.items():
        names = ", ".join(a.name for a in members)
        targets.append({"label": f"batched kernel n={N_STATE} w={width} L={DEFAULT_LANES} "
                                 f"({names})",
                        "kind": members[0].kind, "layout": members[0].layout,
                        "method": "batched", "lanes": DEFAULT_LANES})
        if not every_kernel:
            return targets
    first = archs[0]
    targets.append({"label": "per-run kernel (every layout)", "kind": first.kind,
                    "layout": first.layout, "method": "per-run", "lanes": DEFAULT_LANES})
    return targets


def install_command(targets: Sequence[dict[str, Any]], folder: Path) -> tuple[list[str], str]:
    """``mc warm --jobs 2`` as ``make venv`` runs it (its default: the paper's studies and
    ``studies/smoke.toml``), and what it warms.

    A quick pass (its targets hold no per-run kernel: the ResNet's batched kernel only)
    warms a study of the ResNet alone, written to ``folder``: its batched and per-run
    kernels, the first of which is the probe's.
    """
    command = [*mc_command(), "warm", "--jobs", str(INSTALL_JOBS)]
    if any(t["method"] == "per-run" for t in targets):
        return command, "as make venv runs it"
    study = folder / "resnet.toml"
    study.write_text(MC_STUDY.format(t_final=1.0, dt=1e-3, seeds=1))
    return [*command, str(study)], "of the ResNet alone (quick: make venv warms the paper's)"


def _cache_env(cache_dir: Path | None) -> dict[str, str]:
    """The caller's environment with ``cache_dir`` as Numba's cache (None: the caller's)."""
    return dict(CALLER_ENV) if cache_dir is None else \
        dict(CALLER_ENV, NUMBA_CACHE_DIR=str(cache_dir))


def run_install(command: list[str], cache_dir: Path | None) -> tuple[float, str]:
    """Run ``command`` (``mc warm``) with ``cache_dir`` as Numba's cache (None: the caller's):
    its wall time and its summary line."""
    start = time.perf_counter()
    done = subprocess.run(command, env=_cache_env(cache_dir), cwd=ROOT, capture_output=True,
                          text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"mc warm failed ({done.returncode}):\n{done.stderr}")
    return wall, done.stdout.strip().splitlines()[-1]


class CompileProbe:
    """The compile probe (``compile_probe.py``) in a subprocess with its own Numba cache."""

    def __init__(self, targets: list[dict[str, Any]], cache_dir: Path | None):
        self.start = time.perf_counter()
        self.proc = subprocess.Popen([sys.executable, str(PROBE_PATH), json.dumps(targets)],
                                     env=_cache_env(cache_dir), cwd=ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)

    def result(self) -> dict[str, Any]:
        out, err = self.proc.communicate()
        if self.proc.returncode != 0:
            raise RuntimeError(f"compile probe failed ({self.proc.returncode}):\n{err}")
        data = json.loads(out.strip().splitlines()[-1])
        data["process_s"] = time.perf_counter() - self.start
        return data


class CompileBench:
    """Cold (empty cache) and warm (populated cache) first calls, ``repeats`` of each."""

    def __init__(self, targets: list[dict[str, Any]], repeats: int, cold_caches: bool = True):
        self.targets = targets
        self.repeats = repeats
        self.cold_caches = cold_caches  # False: mc warm runs on the caller's Numba cache
        self._tmp = tempfile.TemporaryDirectory(prefix="resnet-mc-bench-numba-")
        self._dirs: list[Path] = []
        self._first: CompileProbe | None = None

    def _new_dir(self) -> Path:
        path = Path(self._tmp.name) / f"cold{len(self._dirs)}"
        path.mkdir()
        self._dirs.append(path)
        return path

    def start(self) -> None:
        """Launch the first cold probe (it may run beside other work)."""
        log("compile: cold probe 1 (a fresh NUMBA_CACHE_DIR: compiles every kernel)")
        self._first = CompileProbe(self.targets, self._new_dir())

    def finish(self) -> list[CompileResult]:
        if self._first is None:
            self.start()
        assert self._first is not None
        runs = [("cold", self._first.result())]
        try:
            for rep in range(1, self.repeats):
                log(f"compile: cold probe {rep + 1}/{self.repeats}")
                runs.append(("cold", CompileProbe(self.targets, self._new_dir()).result()))
            for rep in range(self.repeats):
                log(f"compile: warm probe {rep + 1}/{self.repeats}")
                runs.append(("warm", CompileProbe(self.targets, self._dirs[-1]).result()))
            install, installed = self._install()
            for rep in range(self.repeats):
                log(f"compile: probe {rep + 1}/{self.repeats} on the cache mc warm filled")
                runs.append(("installed", CompileProbe(self.targets, installed).result()))
        finally:
            self._tmp.cleanup()
        labels = ["import resnet_mc.kernels (numba included)",
                  *(t["label"] for t in self.targets),
                  "whole probe process (interpreter start to exit)"]
        results = {label: CompileResult(label) for label in labels}
        for kind, data in runs:
            values = [data["import_s"], *(data["first_call_s"][t["label"]]
                                          for t in self.targets), data["process_s"]]
            for label, value in zip(labels, values, strict=True):
                if kind != "installed" or label in data["first_call_s"]:
                    getattr(results[label], f"{kind}_s").append(value)
        *probed, whole = results.values()
        return [*probed, install, whole]

    def _install(self) -> tuple[CompileResult, Path | None]:
        """``mc warm`` on an empty cache (the install's cost), then again on it (it loads):
        its row, and the cache it filled. Without ``cold_caches`` (a quick pass) on the
        caller's Numba cache instead (None), which make venv filled: the row's numbers are
        loads."""
        installed = Path(self._tmp.name) / "installed" if self.cold_caches else None
        if installed is not None:
            installed.mkdir()
        command, what = install_command(self.targets, Path(self._tmp.name))
        log(f"compile: mc {' '.join(command[1:])} on "
            f"{'an empty cache (as make venv runs it)' if installed else 'the usual cache'}")
        cold, summary = run_install(command, installed)
        warm, _ = run_install(command, installed)
        found = WARM_SUMMARY.search(summary)
        count = found[0].removeprefix("mc warm: ") + ("y" if found[2] == "1" else "ies") \
            if found else summary
        return CompileResult(f"mc warm --jobs {INSTALL_JOBS} {what} ({count})",
                             cold_s=[cold], warm_s=[warm]), installed

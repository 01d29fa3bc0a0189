"""Compile time: the first call of each kernel in a fresh process, cold and warm cache.

:func:`compile_targets` picks one probe target per distinct compiled kernel;
:class:`CompileProbe` runs ``benchmarks/compile_probe.py`` in a subprocess with its own
``NUMBA_CACHE_DIR``; :class:`CompileBench` runs the cold probes (each on an empty cache: they
compile) and the warm ones (on a populated cache: they load), the first cold one possibly
beside other work.
"""

from __future__ import annotations

import json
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

PROBE_PATH = Path(__file__).resolve().parents[1] / "compile_probe.py"


@dataclass
class CompileResult:
    """First-call seconds of one kernel (or of the import) in fresh processes."""

    label: str
    cold_s: list[float] = field(default_factory=list)
    warm_s: list[float] = field(default_factory=list)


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


class CompileProbe:
    """The compile probe (``compile_probe.py``) in a subprocess with its own Numba cache."""

    def __init__(self, targets: list[dict[str, Any]], cache_dir: Path):
        env = dict(CALLER_ENV, NUMBA_CACHE_DIR=str(cache_dir))
        self.start = time.perf_counter()
        self.proc = subprocess.Popen([sys.executable, str(PROBE_PATH), json.dumps(targets)],
                                     env=env, cwd=ROOT, stdout=subprocess.PIPE,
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

    def __init__(self, targets: list[dict[str, Any]], repeats: int):
        self.targets = targets
        self.repeats = repeats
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
                getattr(results[label], f"{kind}_s").append(value)
        return list(results.values())

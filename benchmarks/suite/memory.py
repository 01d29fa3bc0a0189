"""A measured subprocess tree: wall time, CPU time and peak memory of a command and its workers.

:func:`run_tree` runs a command and samples the memory of its process tree from /proc
(:class:`TreeMemory`) until it exits; the CPU time is that of the descendants it reaps.
:func:`tree_cpu_s` reads what a live tree has used so far, by role. Outside Linux (no
/proc) the memory and live CPU figures are None.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: The peak-memory figures of :class:`ProcessStats` that the mc results keep.
MEMORY_FIELDS = ("peak_tree_rss_mb", "peak_tree_pss_mb", "sum_process_peak_rss_mb")


@dataclass
class ProcessStats:
    """One finished subprocess tree: wall time, output and peak memory (MB; None: no /proc)."""

    returncode: int
    wall_s: float
    cpu_s: float | None
    stdout: str
    stderr: str
    peak_tree_rss_mb: float | None
    peak_tree_pss_mb: float | None
    sum_process_peak_rss_mb: float | None


def _proc_children() -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rpartition(")")[2].split()[1])
        children.setdefault(ppid, []).append(int(entry.name))
    return children


def _proc_fields_kb(path: str, keys: tuple[str, ...]) -> dict[str, int]:
    """The ``key: N kB`` lines of a /proc file ({} if the process is gone)."""
    found: dict[str, int] = {}
    try:
        for line in Path(path).read_text().splitlines():
            key, _, value = line.partition(":")
            if key in keys:
                found[key] = int(value.split()[0])
    except (OSError, ValueError, IndexError):
        return {}
    return found


class TreeMemory:
    """Peak memory of a process and its descendants, from samples of /proc.

    ``rss`` / ``pss``: the largest sum over the tree seen in one sample (PSS splits shared
    pages, e.g. the numba and pyarrow libraries, among the processes that map them).
    ``hwm``: each process's own peak RSS (VmHWM, exact); their sum bounds the tree's peak
    RSS from above, spikes shorter than the sampling interval included.
    """

    available = Path("/proc/self/smaps_rollup").exists()

    def __init__(self, root: int):
        self.root = root
        self.rss = self.pss = 0
        self.hwm: dict[int, int] = {}

    def sample(self) -> None:
        children = _proc_children()
        stack, rss, pss = [self.root], 0, 0
        while stack:
            pid = stack.pop()
            stack.extend(children.get(pid, ()))
            rollup = _proc_fields_kb(f"/proc/{pid}/smaps_rollup", ("Rss", "Pss"))
            rss, pss = rss + rollup.get("Rss", 0), pss + rollup.get("Pss", 0)
            hwm = _proc_fields_kb(f"/proc/{pid}/status", ("VmHWM",)).get("VmHWM", 0)
            self.hwm[pid] = max(self.hwm.get(pid, 0), hwm)
        self.rss, self.pss = max(self.rss, rss), max(self.pss, pss)


#: The roles :func:`tree_cpu_s` splits a tree's CPU into.
CPU_ROLES = ("mc", "workers", "helpers")
#: In the command line of a loky worker process (what ``mc run --jobs N`` starts).
_LOKY_WORKER = "popen_loky_posix"


def tree_cpu_s(root: int) -> dict[str, float] | None:
    """CPU seconds (user + system) that the process tree of ``root`` has used so far, by role.

    ``mc``: the root, with the children it has reaped (its git calls); ``workers``: loky's
    worker processes; ``helpers``: every other process (loky's and multiprocessing's
    resource trackers), each with what it reaped. Processes that have ended and were reaped
    count in their parent's; a worker killed but not yet reaped is lost (none is before a
    first batch). None without /proc. Read in a few ms, so that a poller can take it at
    the moment it sees something happen.
    """
    if not Path("/proc/self/stat").exists():
        return None
    tick = os.sysconf("SC_CLK_TCK")
    children = _proc_children()
    used = dict.fromkeys(CPU_ROLES, 0.0)
    stack = [root]
    while stack:
        pid = stack.pop()
        stack.extend(children.get(pid, ()))
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
            command = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:  # it ended meanwhile: its parent's figures count it once reaped
            continue
        utime, stime, cutime, cstime = (int(v) for v in fields[11:15])
        role = ("mc" if pid == root else
                "workers" if _LOKY_WORKER.encode() in command else "helpers")
        used[role] += (utime + stime + cutime + cstime) / tick
    return used


def _children_cpu_s() -> float | None:
    """User + system CPU seconds of every reaped descendant of this process so far."""
    try:
        import resource
    except ImportError:
        return None
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_tree(cmd: list[str], env: dict[str, str], cwd: Path,
             interval: float = 0.1) -> ProcessStats:
    """Run ``cmd`` and sample its process tree's memory until it exits.

    ``cpu_s`` is the CPU time of the tree: every process that mc reaps (its workers) is
    counted in mc's, which is counted in ours when we reap it.
    """
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        cpu_before = _children_cpu_s()
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=err, text=True)
        memory = TreeMemory(proc.pid)
        while TreeMemory.available and proc.poll() is None:
            memory.sample()
            time.sleep(interval)
        proc.wait()
        wall = time.perf_counter() - start
        cpu_after = _children_cpu_s()
        cpu = None if cpu_before is None or cpu_after is None else cpu_after - cpu_before
        out.seek(0)
        err.seek(0)

        def mb(kb: int) -> float | None:
            return kb / 1024.0 if TreeMemory.available else None

        return ProcessStats(proc.returncode, wall, cpu, out.read(), err.read(), mb(memory.rss),
                            mb(memory.pss), mb(sum(memory.hwm.values())))

"""``mc run``'s progress through the real command: the rate is the runs this command computed
per second, the diverged count includes the stored runs, and a study whose runs are all
stored starts no worker and answers about as fast as ``mc status``.

The progress bar's last state is printed on stderr when it is not a terminal (as here).
"""

from __future__ import annotations

import re
import statistics
import time

from .conftest import TINY_STUDY, run_mc

#: The paper's plant at n = 10 (seed 0) without a network diverges at these gains within
#: the horizon in some runs, not in others; and a small ResNet that does not.
#: The tiny study on the paper's plant size with networks of the paper's hidden width, whose
#: kernels ``make venv`` compiled (n = w = 10): some of its runs diverge (the shallow net's
#: and ``none``'s), not all (the ResNet's).
DIVERGING = TINY_STUDY.replace('name = "tiny"', 'name = "diverging"').replace(
    "seed = 3\nn = 3", "seed = 0\nn = 10").replace("t_final = 0.3", "t_final = 1.0").replace(
    "width = 3", "width = 10").replace('name = "shallow-4"\nkind = "shallow"\nwidth = 4',
                                       'name = "shallow-10"\nkind = "shallow"\nwidth = 10')

BAR = re.compile(r"(?P<stored>\d+)/(?P<total>\d+) runs, (?P<diverged>\d+) diverged"
                 r"(.*?(?P<rate>[\d,]+\.\d) runs/s)?")
LINE_RATE = re.compile(r": (?P<runs>\d+) runs \((?P<diverged>\d+) diverged\) in [\d.]+ s, "
                       r"(?P<rate>[\d.]+) runs/s; (?P<stored>\d+) of (?P<selected>\d+) were "
                       r"already stored")


def _bar(stderr: str) -> re.Match[str]:
    """The progress bar's last state (the last line that shows it)."""
    hits = [m for line in stderr.splitlines() if (m := BAR.search(line))]
    assert hits, stderr
    return hits[-1]


def _status_counts(stdout: str) -> dict[str, tuple[int, int]]:
    """``mc status``'s (done, diverged) per architecture."""
    found = re.findall(r"│ (\S+)\s*│\s*(\d+)\s*│\s*(\d+)\s*│", stdout)
    return {arch: (int(done), int(div)) for arch, done, div in found}


def test_the_rate_of_a_resumed_study_is_of_the_runs_it_computed(tiny, tmp_path):
    """Half the seeds stored, then the rest with two workers: the bar's rate is the runs
    this command computed over its time (the summary line's), not rich's speed between the
    last batches (two workers end theirs a few ms apart: thousands of runs/s)."""
    results = tmp_path / "results"
    first = run_mc("run", tiny, "--results", results, "--seeds", "0:3", "--quiet", timeout=900)
    assert first.returncode == 0, first.stderr
    done = run_mc("run", tiny, "--results", results, "--jobs", "2", "--batch-size", "1",
                  timeout=900)
    assert done.returncode == 0, done.stderr
    line = LINE_RATE.search(done.stdout)
    assert line and (line["runs"], line["stored"]) == ("9", "9"), done.stdout
    bar = float(_bar(done.stderr)["rate"].replace(",", ""))
    assert abs(bar - float(line["rate"])) <= 0.1 * float(line["rate"]) + 0.1, \
        (bar, line["rate"], done.stderr)


def test_a_complete_study_starts_no_worker_and_counts_the_stored_diverged(tmp_path):
    """Run to the end, then again: the second starts no worker (no backend line), shows
    every selected run stored with the diverged count mc status gives (some, not none), and
    takes about as long as mc status (median of 3 each, interleaved)."""
    study = tmp_path / "diverging.toml"
    study.write_text(DIVERGING)
    results = tmp_path / "results"
    first = run_mc("run", study, "--results", results, "--quiet", timeout=900)
    assert first.returncode == 0, first.stderr
    status = run_mc("status", study, "--results", results)
    counts = _status_counts(status.stdout)
    diverged = sum(d for _, d in counts.values())
    assert sum(n for n, _ in counts.values()) == 18 and 0 < diverged < 18, status.stdout
    again = run_mc("run", study, "--results", results)
    assert again.returncode == 0, again.stderr
    assert "worker" not in again.stderr, again.stderr
    bar = _bar(again.stderr)
    assert (bar["stored"], bar["total"], int(bar["diverged"])) == ("18", "18", diverged), \
        again.stderr
    assert "0 runs (0 diverged)" in again.stdout and "18 of 18 were already stored" in \
        again.stdout
    times: dict[str, list[float]] = {"run": [], "status": []}
    for _ in range(3):
        for command in times:
            start = time.perf_counter()
            assert run_mc(command, study, "--results", results).returncode == 0
            times[command].append(time.perf_counter() - start)
    run_s, status_s = (statistics.median(times[c]) for c in ("run", "status"))
    assert run_s <= 1.5 * status_s + 0.2, times

"""The local workers' start (:mod:`resnet_mc.pipeline.local_pool`): a Ctrl-C pressed while
they spawn is held and raised in ``mc run`` once they are spawned, and the workers, spawned
with it blocked, never see it. (tests/pipeline/test_work.py sends it to a whole ``mc run``.)

Each check runs in a fresh interpreter: a KeyboardInterrupt, and a pool, of its own.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

#: Starts a pool of two while a SIGINT comes in the middle of the spawning (sent to this
#: process, or to the whole process group, workers included), then prints what happened:
#: once loky has spawned the workers, whether each runs and has SIGINT blocked (its /proc
#: status), then "interrupted" where the start ended in KeyboardInterrupt, "lost" where it
#: returned.
PROBE = """\
import os, signal, sys, time
import joblib
from joblib.externals.loky import get_reusable_executor
from resnet_mc.pipeline import local_pool

to_group = sys.argv[1] == "group"
real = joblib.Parallel.__call__

def sigint_blocked(pid):
    with open(f"/proc/{pid}/status") as status:
        mask = next(int(line.split()[1], 16) for line in status if line.startswith("SigBlk"))
    return bool(mask >> (signal.SIGINT - 1) & 1)

def pressed_while_spawning(self, *args, **kwargs):
    if to_group:
        os.killpg(os.getpgrp(), signal.SIGINT)
    else:
        os.kill(os.getpid(), signal.SIGINT)
    started = real(self, *args, **kwargs)
    for worker in get_reusable_executor(reuse=True)._processes.values():
        time.sleep(0.2)  # a SIGINT to the group reached the worker by now
        print(f"worker alive={worker.is_alive()} sigint_blocked={sigint_blocked(worker.pid)}",
              flush=True)
    return started

joblib.Parallel.__call__ = pressed_while_spawning
try:
    local_pool.start_pool(2)
    time.sleep(0.5)  # a lost SIGINT would not come later either
    print("lost", flush=True)
except KeyboardInterrupt:
    print("interrupted", flush=True)
local_pool.stop_pool()
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("sent_to", ["process", "group"])
def test_a_ctrl_c_while_the_workers_spawn_is_raised_after_it_and_spares_them(sent_to):
    done = subprocess.run([sys.executable, "-c", PROBE, sent_to], capture_output=True,
                          text=True, timeout=120, start_new_session=True, check=False)
    lines = done.stdout.splitlines()
    assert lines == ["worker alive=True sigint_blocked=True"] * 2 + ["interrupted"], \
        done.stdout + done.stderr
    assert "Traceback" not in done.stderr, done.stderr

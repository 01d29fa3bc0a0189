"""Which compiled kernel a call uses (its key) and what Numba compiled during a block."""

from __future__ import annotations

import numba
import numpy as np

from resnet_mc.kernels import Scenario, network_layout
from resnet_mc.kernels.precompile import (
    batched_kernel_key,
    per_run_kernel_key,
    simulate_kernel_key,
    watch_compiles,
)


def test_layouts_of_one_hidden_width_share_a_batched_kernel():
    resnet = network_layout("resnet", 4, blocks=3, width=4)
    connected = network_layout("fully-connected", 4, blocks=3, width=4)
    none = network_layout("none", 4)
    wide = network_layout("shallow", 4, width=8)
    keys = {batched_kernel_key(layout) for layout in (resnet, connected, none)}
    assert len(keys) == 1
    assert batched_kernel_key(wide) not in keys
    assert keys.pop().describe() == "batched kernel n=4 w=4 L=32, tanh"
    assert batched_kernel_key(resnet, lanes=8).describe() == "batched kernel n=4 w=4 L=8, tanh"


def test_the_per_run_kernel_is_one_per_variant_whatever_the_sizes():
    keys = {per_run_kernel_key(network_layout("shallow", n, width=w))
            for n, w in ((4, 4), (10, 100))}
    assert len(keys) == 1
    sigmoid = network_layout("resnet", 4, blocks=1, width=4, activation="sigmoid")
    key = per_run_kernel_key(sigmoid)
    assert key not in keys
    assert key.describe() == "per-run kernel, sigmoid"


def test_the_kernel_simulate_calls_is_named_by_its_controller_and_input_gain():
    resnet = network_layout("resnet", 4, blocks=1, width=4)
    noise = Scenario(measurement_noise=np.zeros((1, 2, 4)), disturbance=np.zeros((2, 4)))
    assert simulate_kernel_key(resnet, None) == batched_kernel_key(resnet)
    assert simulate_kernel_key(resnet, noise) == batched_kernel_key(resnet)
    for controller in (dict(robust="sat"), dict(robust="tanh"), dict(adaptation="projection")):
        assert simulate_kernel_key(resnet, None, **controller) == per_run_kernel_key(resnet)
    gained = Scenario(drift=numba.njit(lambda x, p: x), input_gain=numba.njit(lambda x, p: x))
    assert simulate_kernel_key(resnet, gained) == per_run_kernel_key(resnet)
    assert simulate_kernel_key(resnet, None, adaptation="e-mod", lanes=8) == \
        batched_kernel_key(resnet, lanes=8)


def test_watch_compiles_sees_a_first_call_and_not_a_second():
    @numba.njit(cache=False)
    def inner(x):
        return 2.0 * x

    @numba.njit(cache=False)
    def twice(x):
        return inner(x)

    with watch_compiles() as first:
        twice(1.0)
    with watch_compiles() as second:
        twice(2.0)
    # the helper compiled inside the outer function's compilation is not an outermost one
    assert [f.py_func for f in first.functions] == [twice.py_func]
    assert first.per_process == first.functions and first.cached == []
    assert second.functions == []

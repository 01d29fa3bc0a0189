"""Time the first calls of the kernels in a fresh process (run by ``bench.py``).

``python benchmarks/compile_probe.py SPEC`` where SPEC is a JSON list of targets
``{"label", "kind", "layout": {network_layout keywords}, "method", "lanes"}``. Prints one JSON
object: ``{"import_s": …, "first_call_s": {label: seconds}}``. Each first call simulates two
steps of two runs of the paper plant, so it measures compilation (with an empty
``NUMBA_CACHE_DIR``) or loading from Numba's cache (with a populated one), not the work. Its
calls have the argument types of ``mc run``'s, so on the cache ``mc warm`` filled they load
what ``mc warm`` compiled; one that compiles there instead shows it as a compile time.

Kept apart from ``bench.py`` so that nothing of ``resnet_mc`` is imported before the import
is timed.
"""

from __future__ import annotations

import json
import sys
import time


def main(spec: str) -> dict:
    start = time.perf_counter()
    from resnet_mc.kernels import network_layout, simulate
    from resnet_mc.pipeline.randomness import draw_plant, initial_weights

    import_s = time.perf_counter() - start
    plant = draw_plant(0, 10)
    first_call_s: dict[str, float] = {}
    for target in json.loads(spec):
        layout = network_layout(target["kind"], 10, **target["layout"])
        theta0 = initial_weights(range(2), layout.n_weights, 0.05)
        start = time.perf_counter()
        simulate(layout, plant.A, plant.x0, plant.omega, theta0, dt=1e-3, n_steps=2,
                 sigma_e=2.0, sigma_s=2.0, gamma=1.0, method=target["method"],
                 lanes=target["lanes"])
        first_call_s[target["label"]] = time.perf_counter() - start
    return {"import_s": import_s, "first_call_s": first_call_s}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1])))

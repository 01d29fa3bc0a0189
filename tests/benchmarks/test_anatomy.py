"""The split of a batched run's time in ``make bench`` (benchmarks/suite/anatomy.py).

The tanh count comes from the layout and must be the paper's hidden units; the frozen run
must really run with γ = 0 (the gain the kernels read to skip the reverse pass); the parts
are the differences of medians, the tanh share count × steps × ns; a real tiny measurement
gives a row per network and none as the base, and the Targets table its ResNet row.
"""

from __future__ import annotations

import pytest

from resnet_mc.kernels import network_layout


@pytest.fixture(scope="module")
def anatomy(bench_import):
    return bench_import("suite.anatomy")


@pytest.mark.parametrize(("kind", "sizes", "expected"), [
    ("resnet", {"blocks": 10, "hidden_layers": 1, "width": 10}, 100),
    ("fully-connected", {"blocks": 10, "hidden_layers": 1, "width": 10}, 100),
    ("resnet", {"blocks": 2, "hidden_layers": 3, "width": 4}, 2 * 3 * 4),
    ("shallow", {"width": 100}, 100),
    ("shallow", {"width": 7}, 7),
    ("none", {}, 0),
])
def test_tanh_per_step_is_the_hidden_units(anatomy, kind, sizes, expected):
    assert anatomy.tanh_per_step(network_layout(kind, 10, **sizes)) == expected


def test_the_frozen_run_is_the_same_call_with_gamma_zero(bench_import, monkeypatch):
    kernels, config = bench_import("suite.kernels"), bench_import("suite.config")
    seen = []
    real = kernels.simulate

    def recording(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(kernels, "simulate", recording)
    arch = next(a for a in config.PAPER_ARCHITECTURES if a.name == "shallow-10")
    case = kernels.KernelCase(arch, config.Controller(), 2)
    case.simulate("batched", 32, 2, 3)
    case.simulate("batched", 32, 2, 3, gamma=0.0)
    assert [k["gamma"] for k in seen] == [config.Controller().gamma, 0.0]
    assert {k: v for k, v in seen[0].items() if k != "gamma"} == \
        {k: v for k, v in seen[1].items() if k != "gamma"}


def test_parts_are_medians_of_the_differences_repeat_by_repeat(anatomy):
    # a machine that slows down from repeat to repeat: the reverse pass's differences are
    # 3, 5, 4 (median 4), while the difference of the medians would say 9.0 − 4.0 = 5
    arch = anatomy.ArchAnatomy("resnet", 100, full_ms=[6.0, 9.0, 12.0], frozen_ms=[3.0, 4.0, 8.0])
    result = anatomy.Anatomy(32, base_ms=[1.0, 2.0, 5.0], archs=[arch], tanh_ns=1.5)
    assert result.parts_ms(arch) == pytest.approx(
        {"base": 2.0, "forward": 2.0, "reverse": 4.0, "total": 9.0,
         "tanh": 100 * 10_000 * 1.5e-6})
    assert "tanh" not in anatomy.Anatomy(32, base_ms=[1.0, 2.0, 5.0],
                                         archs=[arch]).parts_ms(arch)


def test_a_real_tiny_measurement_and_its_targets_row(anatomy, bench_import):
    config, targets, machine = (bench_import("suite.config"), bench_import("suite.targets"),
                                bench_import("suite.machine"))
    archs = [a for a in config.PAPER_ARCHITECTURES if a.name in ("shallow-10", "none")]
    assert anatomy.measure_anatomy(archs[1:], config.QUICK, config.Controller()) is None
    result = anatomy.measure_anatomy(archs, config.QUICK, config.Controller())
    assert [a.arch for a in result.archs] == ["shallow-10"] and result.archs[0].tanh_per_step == 10
    assert len(result.base_ms) == len(result.archs[0].full_ms) == config.QUICK.repeats
    assert all(t > 0 for t in (*result.base_ms, *result.archs[0].frozen_ms, result.tanh_ns))
    text = anatomy.markdown(result, 7.0)
    parts = result.parts_ms(result.archs[0])
    assert f"| shallow-10 | 10 | {parts['base']:.2f} |" in " ".join(text.split())
    assert "≤ 7.0 ms" in text
    # the Targets table gives the ResNet's split, and says what it needs without it
    rows = {r.figure: r for r in targets.target_rows(targets.Figures())}
    assert rows["batched kernel, resnet: where a run's time goes"].verdict == \
        "n/a: needs the kernels section with none"
    resnet = anatomy.ArchAnatomy("resnet", 100, full_ms=[8.0], frozen_ms=[4.0])  # one repeat
    figures = targets.Figures.collect(
        kernels=[], peak=machine.Peak("", None, ""), compiled=[], scenarios=None,
        first_batch=None, mc=[], mc_memory=[], l2=None, lanes=32,
        anatomy=anatomy.Anatomy(32, base_ms=[1.0], archs=[resnet], tanh_ns=2.0))
    row = {r.figure: r for r in targets.target_rows(figures)}[
        "batched kernel, resnet: where a run's time goes"]
    assert row.verdict == "stated"
    assert row.measured == ("plant and control law 1.00, forward pass 3.00, of which 100 tanh "
                            "2.00, reverse pass and update 4.00 ms (L = 32)")

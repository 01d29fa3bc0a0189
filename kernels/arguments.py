"""What :func:`~resnet_mc.kernels.simulate.simulate` and ``simulate_trace`` check and convert
before they call a kernel: the controller's numbers (:class:`Controller`, the kernels'
scalar arguments in their order), the plant's arrays, and a layout's sizes and arrays.

Each check raises a ``ValueError`` that names the argument and what it must be.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from resnet_mc.kernels.layout import NetworkLayout, gradient_layout_code
from resnet_mc.kernels.scenario import Scenario, finite_array
from resnet_mc.kernels.vocabulary import ADAPTATION_LAWS, ROBUST_TERMS


class Controller(NamedTuple):
    """The controller's and the horizon's numbers as the per-run kernel takes them, in its
    order (the law, the gradient layout and the robust term as codes)."""

    dt: float
    n_steps: int
    sigma_e: float
    sigma_s: float
    gamma: float
    adaptation: int
    sigma_theta: float
    gradient_layout: int
    q: float
    r: float
    robust: int = 0
    robust_width: float = 0.0
    theta_bar: float = 0.0

    @property
    def paper(self) -> tuple:
        """The arguments the batched kernel takes (ρ = sgn: no robust term's code or width,
        no θ̄)."""
        return tuple(self)[:10]


def finite(name: str, value: float, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a float, refused where it is NaN or ±inf (or not > 0, not ≥ 0)."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonneg and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def checked_controller(dt, n_steps, sigma_e, sigma_s, gamma, adaptation, sigma_theta,
                       gradient_layout, q, r, robust="sgn", robust_width=0.0,
                       theta_bar=0.0) -> Controller:
    """:func:`~resnet_mc.kernels.simulate.simulate`'s controller arguments checked, as the
    kernels take them."""
    if robust not in ROBUST_TERMS:
        raise ValueError(f"robust must be one of {', '.join(ROBUST_TERMS)}; got {robust!r}")
    if robust != "sgn":
        finite("robust_width", robust_width, positive=True)
    if adaptation == "projection":
        finite("theta_bar", theta_bar, positive=True)
    if adaptation not in ADAPTATION_LAWS:
        raise ValueError(
            f"adaptation must be one of {', '.join(ADAPTATION_LAWS)}; got {adaptation!r}"
        )
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    return Controller(
        dt=finite("dt", dt, positive=True),
        n_steps=int(n_steps),
        sigma_e=finite("sigma_e", sigma_e),
        sigma_s=finite("sigma_s", sigma_s),
        gamma=finite("gamma", gamma),
        adaptation=ADAPTATION_LAWS.index(adaptation),
        sigma_theta=finite("sigma_theta", sigma_theta),
        gradient_layout=gradient_layout_code(gradient_layout),
        q=finite("q", q),
        r=finite("r", r),
        robust=ROBUST_TERMS.index(robust),
        robust_width=finite("robust_width", robust_width),
        theta_bar=finite("theta_bar", theta_bar),
    )


def checked_plant(layout: NetworkLayout, A, x0, omega,
                  scenario: Scenario | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, x0 and ω checked; A (ω) may be None where the scenario has a drift (a reference)."""
    n = layout.n
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    if x0.shape != (n,):
        raise ValueError(f"x0 must have shape ({n},), got {x0.shape}")
    arrays = [("x0", x0)]
    if A is None and (scenario is None or scenario.drift is None):
        raise ValueError("A is None: give A, or a scenario with a drift")
    if A is None:
        A = np.zeros((0, 0))
    else:
        A = np.ascontiguousarray(A, dtype=np.float64)
        if A.shape != (n, 6 * n):
            raise ValueError(f"A must have shape ({n}, {6 * n}), got {A.shape}")
        arrays.insert(0, ("A", A))
    if omega is None and (scenario is None or scenario.reference is None):
        raise ValueError("omega is None: give omega, or a scenario with a reference")
    if omega is None:
        omega = np.zeros(0)
    else:
        omega = np.ascontiguousarray(omega, dtype=np.float64)
        if omega.shape != (n,):
            raise ValueError(f"omega must have shape ({n},), got {omega.shape}")
        arrays.append(("omega", omega))
    for name, arr in arrays:
        finite_array(name, arr)
    return A, x0, omega


def hidden_width(layout: NetworkLayout) -> int:
    """The hidden width w of a layout whose matrices are n×w, w×w, …, w×n per block."""
    if layout.n_matrices == 0:
        return layout.n
    w = int(layout.fan_out[0])
    for p in range(layout.n_blocks):
        first, last = int(layout.block_start[p]), int(layout.block_start[p + 1]) - 1
        for m in range(first, last + 1):
            want = (layout.n if m == first else w, layout.n if m == last else w)
            if (int(layout.fan_in[m]), int(layout.fan_out[m])) != want:
                raise ValueError(
                    "the batched kernel needs blocks of n×w, w×w, …, w×n matrices as built "
                    "by network_layout; use method='per-run' for other layouts"
                )
    return w


def layout_args(layout: NetworkLayout) -> tuple:
    """The layout's arrays in the kernels' order."""
    return (layout.fan_in, layout.fan_out, layout.offset, layout.block_start,
            layout.shortcut, layout.act_offset)

"""The configuration keys the panel shows, each bound to one kind of widget.

Labels use the paper's names (``alpha_1`` .. ``alpha_4``, ``zeta_f``, ``horizon N``,
``period T``, ``r``, ``k_x``, ``k_y``). Weights that span decades are log10 sliders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pepper_mpc.sim import SIMULATORS
from pepper_mpc.solvers import available_backends


@dataclass(frozen=True)
class Field:
    """One configuration key bound to one widget.

    ``kind``: ``log`` (a slider over log10 of the value), ``slider``, ``int`` (integer
    slider) or ``dropdown`` (``options`` maps the label shown to the YAML value).
    """

    section: str
    key: str
    label: str
    kind: str
    lo: float = 0.0
    hi: float = 1.0
    step: float = 0.1
    options: dict[str, str] = field(default_factory=dict)
    hint: str = ""

    def to_widget(self, value: Any) -> Any:
        if self.kind == "log":
            return float(min(self.hi, max(self.lo, math.log10(max(float(value), 1e-300)))))
        if self.kind == "dropdown":
            return next((k for k, v in self.options.items() if v == value), str(value))
        if self.kind == "int":
            return int(value)
        return float(value)

    def from_widget(self, value: Any) -> Any:
        if self.kind == "log":
            return float(10.0 ** float(value))
        if self.kind == "dropdown":
            return self.options.get(value, value)
        if self.kind == "int":
            return int(value)
        return float(value)

    def same(self, a: Any, b: Any) -> bool:
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            return math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12)
        return a == b


def log_marks(lo: int, hi: int, every: int) -> tuple:
    return tuple(
        (e, f"1e{e}" if e not in (0, 1) else ("1" if e == 0 else "10"))
        for e in range(lo, hi + 1, every)
    )


WEIGHTS = [
    Field(
        "weights",
        "alpha1",
        "alpha_1 (log10)",
        "log",
        -3,
        4,
        0.1,
        hint="O1 base velocity tracking (eq 13); the slider is log10 of the weight",
    ),
    Field(
        "weights",
        "alpha2",
        "alpha_2 (log10)",
        "log",
        -3,
        4,
        0.1,
        hint="O2 base position tracking (eq 16); log10 of the weight",
    ),
    Field(
        "weights",
        "alpha3",
        "alpha_3 (log10)",
        "log",
        -3,
        6,
        0.1,
        hint="O3 robustness: CoP and body centring (eq 17); log10 of the weight",
    ),
    Field(
        "weights",
        "alpha4",
        "alpha_4 (log10)",
        "log",
        -8,
        0,
        0.1,
        hint="O4 jerk smoothness (eq 26); log10 of the weight",
    ),
    Field(
        "weights",
        "zeta_f",
        "zeta_f",
        "slider",
        0.0,
        1.0,
        0.05,
        hint="share of CoP centring in O3 (0: body straight above the base)",
    ),
]
CONTROLLER = [
    Field(
        "controller",
        "horizon",
        "horizon N",
        "int",
        2,
        200,
        1,
        hint="samples in the horizon (the QP is rebuilt between periods)",
    ),
    Field("controller", "period", "period T (s)", "slider", 0.02, 0.3, 0.01, hint="control period"),
    Field(
        "controller",
        "model",
        "model",
        "dropdown",
        options={"2-mass": "two_mass", "1-mass": "one_mass"},
    ),
    Field("controller", "loop", "loop", "dropdown", options={"closed": "closed", "open": "open"}),
    Field(
        "controller",
        "feedback",
        "feedback",
        "dropdown",
        options={"position": "position", "full": "full"},
        hint="closed loop: measured positions + predicted rates, or the whole measured state",
    ),
    Field(
        "controller",
        "wheel_lag_compensation",
        "wheel lag feed-forward (s)",
        "slider",
        0.0,
        0.2,
        0.005,
        hint="command (v + tau a) / (1 - e) to a first-order wheel loop; 0: off",
    ),
    Field(
        "controller",
        "wheel_gain_compensation",
        "wheel gain feed-forward",
        "slider",
        0.0,
        0.2,
        0.005,
        hint="the e of that feed-forward (steady-state shortfall); 0: off",
    ),
    Field(
        "sim",
        "kind",
        "simulator",
        "dropdown",
        options={kind: kind for kind in SIMULATORS},
    ),
    Field(
        "controller",
        "solver",
        "solver",
        "dropdown",
        options={name: name for name in available_backends()},
    ),
    Field(
        "controller",
        "yaw",
        "yaw mode",
        "dropdown",
        options={"fixed": "fixed", "follow path": "follow_path"},
    ),
]
ADVANCED = [
    Field(
        "limits",
        "base_velocity",
        "v max (m/s)",
        "slider",
        0.1,
        3.0,
        0.05,
        hint="base velocity box (eq 32)",
    ),
    Field(
        "limits",
        "base_acceleration",
        "a max (m/s^2)",
        "slider",
        0.1,
        5.0,
        0.05,
        hint="base acceleration box (eq 33)",
    ),
    Field(
        "robot",
        "support_radius",
        "r (m)",
        "slider",
        0.03,
        0.2,
        0.005,
        hint="radius of D' (inradius of the wheel triangle D); D'' follows",
    ),
    Field(
        "robot",
        "body_reach_x",
        "k_x (m)",
        "slider",
        0.01,
        0.3,
        0.005,
        hint="half size of H along x (eqs 37-40)",
    ),
    Field(
        "robot",
        "body_reach_y",
        "k_y (m)",
        "slider",
        0.01,
        0.3,
        0.005,
        hint="half size of H along y",
    ),
    Field("limits", "yaw_rate", "yaw rate max (rad/s)", "slider", 0.1, 6.0, 0.1),
    Field("limits", "yaw_acceleration", "yaw acc. max (rad/s^2)", "slider", 0.1, 12.0, 0.1),
    Field("robot", "base_mass", "m_b (kg)", "slider", 1.0, 60.0, 0.5),
    Field("robot", "body_mass", "m_c (kg)", "slider", 1.0, 60.0, 0.5),
    Field("robot", "base_height", "l (m)", "slider", 0.02, 0.5, 0.01),
    Field("robot", "body_height", "h (m)", "slider", 0.2, 1.5, 0.01),
    Field("sim", "seed", "sim seed", "int", 0, 1000, 1),
]

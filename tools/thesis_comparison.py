"""Regenerate docs/thesis_comparison.md: each chapter-5 event, the thesis's value, this project in
the `thesis` and in the `physical` convention, at the listing's 1 s sampling.

    PYTHONPATH=. .venv/bin/python tools/thesis_comparison.py > docs/thesis_comparison.md
"""
from __future__ import annotations

import numpy as np

from rover_stability.model.rover_model import ModelInput, RoverModel
from rover_stability.model.rover_parameters import load_params
from rover_stability.scenarios.thesis_scenarios import configuration, generate, get_scenario
from rover_stability.scenarios.trajectories import delay_times

P = load_params()
RF, RR, LF, LR = 0, 1, 2, 3


def run(case: int, test: int, conv: str):
    s = generate(get_scenario(case, test), P, 1.0)
    return s, RoverModel(P, conv).evaluate(s.model_input())


def intervals(mask, t) -> str:
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = t[i]
        if not m and start is not None:
            out.append(f"[{start:g}, {t[i - 1]:g}]")
            start = None
    if start is not None:
        out.append(f"[{start:g}, {t[-1]:g}]")
    return ", ".join(out) if out else "never"


def off(out, s, idx) -> str:
    return intervals(np.all(out.normal_force[:, idx] <= 0, axis=1), s.t)


rows = []


def both(fn):
    return fn("thesis"), fn("physical")


def row(event, thesis_value, f, why):
    t, p = both(f)
    rows.append((event, thesis_value, t, p, why))


def static_conf0() -> ModelInput:
    """Conf_0 at rest on flat ground: shoulders (physical RF, RR, LF, LR) 45, -45, -45, 45 deg."""
    q = np.zeros((1, 12))
    q[0, 4:8] = np.radians([45, -45, -45, 45])
    z4, z3 = np.zeros((1, 4)), np.zeros((1, 3))
    return ModelInput(q, np.zeros((1, 12)), np.zeros((1, 12)), z4, z4, z4, np.zeros((1, 4), np.uint8),
                      attitude=z3, angular_velocity=z3, angular_acceleration=z3, linear_acceleration=z3)


row("Static Conf_0 on flat ground, N per wheel", "12·3.63/4 = 10.89 N",
    lambda c: f"{RoverModel(P, c).evaluate(static_conf0()).normal_force[0, 0]:.4f} N",
    "Convention-free: no motion, no inertial term.")
for test, val in ((1, "0.0338"), (2, "0.0677"), (3, "0.0846")):
    row(f"Table 5.2, wheel torque, {['', '2', '4', '5'][test]} m/s²", f"±{val} N·m",
        lambda c, test=test: "{:+.4f} / {:+.4f} N·m (its R / L wheels)".format(
            *run(4, test, c)[1].joint_torques[100, [10, 8]]),
        "The thesis prints I_zz θ̈4, the actuator torque that spins the wheel up; the `thesis` convention "
        "flips every inertial term, so its generalized torque has the opposite sign.")
row("Ex.1 (case 4) test 2, 4 m/s²: normal force at t = 200 s", "rear legs 0.5294 N",
    lambda c: "front {:.4f} N, rear {:.4f} N".format(*run(4, 2, c)[1].normal_force[200, [RF, RR]]),
    "`thesis`: the listing's sign of the inertial terms loads the front under forward acceleration, i.e. its "
    "curves describe a rover braking at 4 m/s². `physical` (d'Alembert) loads the rear: the mirror image.")
row(
    "Ex.1 test 3, 5 m/s²: rear legs lose contact",
    "from t = 123 s",
    lambda c: (
        "rear off "
        + off(run(4, 3, c)[1], run(4, 3, c)[0], [RR, LR])
        + "; front off "
        + off(run(4, 3, c)[1], run(4, 3, c)[0], [RF, LF])
    ),
    "Mirror: the physical rover accelerating at 5 m/s² loses its FRONT wheels at the time the thesis's "
    "braking rover loses its rear ones.",
)
row(
    "Ex.1 test 3 (case 1 test 3 is Conf_0 fixed), 5 m/s²",
    "—",
    lambda c: (
        "front off "
        + off(run(1, 3, c)[1], run(1, 3, c)[0], [RF, LF])
        + "; rear off "
        + off(run(1, 3, c)[1], run(1, 3, c)[0], [RR, LR])
    ),
    "Conf_0 at 5 m/s² exceeds the tip limit a·h > g·L/2 (1.19 > 1.03 m²/s²) from the start.",
)
row(
    "Ex.2 (case 6) test 3: its right-front leg (our left front) loses contact",
    "at 118-119 s",
    lambda c: "our LF off " + off(run(6, 3, c)[1], run(6, 3, c)[0], [LF]),
    "Three-leg support (its right rear is off the ground), rolled 30° by the step: closing its right "
    "shoulders moves the load off that front leg. The thesis's inertial sign (a braking rover) adds "
    "to it and the leg lifts at 119 s; the physical sign (accelerating) takes load back to it, which "
    "keeps at least 1.5 N on it.",
)
row(
    "Ex.2 test 2: its right front approaches but keeps contact",
    "keeps contact",
    lambda c: f"min our LF {run(6, 2, c)[1].normal_force[:, LF].min():.3f} N",
    "",
)
row(
    "Ex.3 (case 7) test 3 on the 20.7° incline: rear legs lose contact",
    "from t = 137 s",
    lambda c: (
        "rear off "
        + off(run(7, 3, c)[1], run(7, 3, c)[0], [RR, LR])
        + "; front off "
        + off(run(7, 3, c)[1], run(7, 3, c)[0], [RF, LF])
    ),
    "Needs the elevations to follow the incline under each wheel (docs/departures.md #4). Climbing the "
    "20.7° slope at 2.5 m/s² physically loads the rear wheels: the rear stay down and, as the shoulders "
    "close, the physical rover rears up (front off from 36 s).",
)
for test, val in ((1, "1.5042"), (2, "1.2649"), (3, "0.7454")):
    row(
        f"Ex.4 (case 8) test {test}: delay between front and rear legs",
        f"{val} s",
        lambda c, test=test: f"{delay_times(configuration(get_scenario(8, test).conf_start)[:, 2], 0.4, 0.5)[0]:.4f} s",
        "Convention-free: t_delay = sqrt(wheelbase / (0.5 vv)).",
    )
row(
    "Ex.4 test 3: front legs' normal force during the transition to 30°",
    "becomes zero",
    lambda c: (
        "front off "
        + off(run(8, 3, c)[1], run(8, 3, c)[0], [RF, LF])
        + "; rear off "
        + off(run(8, 3, c)[1], run(8, 3, c)[0], [RR, LR])
    ),
    "Conf_12 (shoulders 20° apart) cannot stand on 30° at all: its static tip angle is "
    "atan((L/2)/h) = atan(0.0695/0.313) = 12.5°, so once on the incline (from 100.75 s) the rear wheels "
    "carry everything (2 × 18.9 N = W cos 30°) in both conventions. The 0.75 s transition itself falls "
    "between the 1 s samples; the 10 Hz bags resolve it.",
)
for test, val in (
    (1, "0.8944 s / never unloaded"),
    (2, "0.6325 s / part of the time"),
    (3, "0.5164 s / most of the time"),
):
    row(
        f"Ex.5 (case 9) test {test}: delay / rear legs unloaded",
        val,
        lambda c, test=test: (
            f"{delay_times(configuration(15)[:, 2], 0.4, float(test))[0]:.4f} s / rear off {np.mean(run(9, test, c)[1].normal_force[:, RR] <= 0):.0%} of samples, front off {np.mean(run(9, test, c)[1].normal_force[:, RF] <= 0):.0%}"
        ),
        "The physical acceleration unloads the FRONT instead.",
    )
row(
    "Ex.5: pitch amplitude",
    "±11.31°",
    lambda c: (
        f"{np.degrees(run(9, 1, c)[1].attitude[:, 1].max()):+.2f}° / {np.degrees(run(9, 1, c)[1].attitude[:, 1].min()):+.2f}°"
    ),
    "Convention-free (kinematics).",
)
row(
    "Ex.6 (case 10): pitch at 100 s and 178 s",
    "−55.22°, +48.26°",
    lambda c: "{:+.2f}°, {:+.2f}°".format(*np.degrees(run(10, 1, c)[1].attitude[[100, 178], 1])),
    "Convention-free; needs the rear tables as printed (docs/departures.md #13).",
)
row(
    "Ex.6, 0.05 m/s²: front / rear legs off",
    "[86, 100] s / [169, 178] s",
    lambda c: (
        off(run(10, 1, c)[1], run(10, 1, c)[0], [RF, LF]) + " / " + off(run(10, 1, c)[1], run(10, 1, c)[0], [RR, LR])
    ),
    "At 0.05 m/s² the inertial terms are ~0.3 N: the lift-offs are the terrain's (the pitch jumps from "
    "−23° to −52° at 86 s). The 3 s difference at the front is the force equations, not the sign: the "
    "listing takes moments about each contact point along fixed U axes, the physical solver balances "
    "the support plane (mean normal); they differ when front and rear wheels stand on different slopes, "
    "here by 0.1-0.3 N at 86-88 s.",
)
row(
    "Ex.6, 1 m/s²: front / rear legs off",
    "never / [164, 178] s",
    lambda c: (
        off(run(10, 3, c)[1], run(10, 3, c)[0], [RF, LF]) + " / " + off(run(10, 3, c)[1], run(10, 3, c)[0], [RR, LR])
    ),
    "At 1 m/s² the physical acceleration loads the rear: the descent's rear lift-off shrinks and the ascent "
    "unloads the front.",
)

print("# Chapter 5's events: the thesis, this project in the `thesis` convention, and in the `physical` one\n")
print("Generated by `tools/thesis_comparison.py` at the listing's 1 s sampling (t = 0, 1, ..., 200 s).")
print('Leg names in the first column are the thesis\'s where it says so; "our" means physical labels')
print('(the thesis\'s right legs are on the physical left, see docs/guide/model.md). "off" lists the closed')
print("intervals of samples where the named wheels all carry no load.\n")
print("| Event | Thesis | `thesis` convention | `physical` convention | Why they differ |")
print("|---|---|---|---|---|")
for ev, tv, t, p, why in rows:
    print(f"| {ev} | {tv} | {t} | {p} | {why} |")

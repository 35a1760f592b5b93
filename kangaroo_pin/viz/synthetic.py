"""A synthetic run log: the real robot model moved kinematically through a few hops (no dynamics).

For demos, examples and tests of the log / replay / plot tools before (or without) a closed-loop run:
``kangaroo replay --demo out.html`` and ``examples/replay.py`` use it. Not physics: the base follows ballistic
flights joined by short stance dips; legs, springs and tail follow smooth periodic profiles.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import RunLogWriter
from kangaroo_pin.viz.scene import model_contact_points

__all__ = ["synthetic_hop_states", "write_synthetic_log"]

GRAVITY_M_PER_S2 = 9.81


def synthetic_hop_states(
    robot: Any,
    *,
    duration_s: float = 1.2,
    rate_hz: float = 500.0,
    speed_m_per_s: float = 0.8,
    stance_time_s: float = 0.14,
    flight_time_s: float = 0.26,
    x0_m: float = 0.0,
) -> dict[str, np.ndarray]:
    """Time histories of a kinematic hopping gait for ``robot`` (sagittal root).

    Returns arrays: t_s (n,), q (n, nq), pitch_rad (n,), in_stance (n,) bool, com_m (n, 3).
    The base height at touchdown is twice the rim radius (legs vertical, standing on the tips).
    """
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    period = stance_time_s + flight_time_s
    tau = np.mod(t, period)
    in_stance = tau < stance_time_s
    z_td = 2.0 * robot.params.rim_radius_m
    vz0 = GRAVITY_M_PER_S2 * flight_time_s / 2.0  # lift-off vertical speed for a flight of flight_time_s
    tf_ = tau - stance_time_s
    z = np.where(
        in_stance, z_td - 0.02 * np.sin(np.pi * tau / stance_time_s), z_td + vz0 * tf_ - 0.5 * GRAVITY_M_PER_S2 * tf_**2
    )
    phase = 2.0 * np.pi * t / period
    pitch = 0.06 * np.sin(phase)
    hip = np.where(in_stance, -0.35 + 0.7 * tau / stance_time_s, 0.35 - 0.7 * (tf_ / flight_time_s))
    spring = np.where(in_stance, 0.25 * np.sin(np.pi * tau / stance_time_s), 0.0)
    tail = robot.params.tail_nominal_rad + 0.35 * np.sin(phase + 0.5)
    q = np.tile(robot.neutral(), (n, 1))
    q[:, 0], q[:, 1], q[:, 2] = x0_m + speed_m_per_s * t, z, pitch
    for leg in ("left", "right"):
        q[:, robot.q_index(f"hip_{leg}")] = hip
        q[:, robot.q_index(f"spring_{leg}")] = spring
    q[:, robot.q_index("tail")] = tail
    com = np.array([robot.com(qi) for qi in q])
    return {"t_s": t, "q": q, "pitch_rad": pitch, "in_stance": in_stance, "com_m": com}


def write_synthetic_log(
    path: str | Path,
    *,
    robot: Any = None,
    duration_s: float = 1.2,
    rate_hz: float = 500.0,
    seed: int = 0,
    overwrite: bool = False,
    **gait: float,
) -> Path:
    """Write a synthetic run log (channels truth, estimate, command, events) to ``path``; returns it.

    ``gait`` passes speed_m_per_s, stance_time_s, flight_time_s, x0_m to synthetic_hop_states. The estimate is
    the true pitch plus a bias and white noise from ``numpy.random.default_rng(seed)``.
    """
    robot = robot or load_robot()
    s = synthetic_hop_states(robot, duration_s=duration_s, rate_hz=rate_hz, **gait)
    rng = np.random.default_rng(seed)
    config = {
        "kind": "synthetic",
        "duration_s": duration_s,
        "rate_hz": rate_hz,
        "seed": seed,
        "robot": {"root": robot.root},
        "gait": gait,
    }
    data = robot.create_data()
    i_hl, i_hr, i_t = robot.q_index("hip_left"), robot.q_index("hip_right"), robot.q_index("tail")
    with RunLogWriter(path, config, overwrite=overwrite) as log:
        prev = False
        for k, t in enumerate(s["t_s"]):
            q = s["q"][k]
            pts = np.zeros((2, 3))
            active = np.zeros(2, dtype=bool)
            found = model_contact_points(robot, q, data=data)
            pts[: len(found)] = found
            active[: len(found)] = True
            log.append(
                "truth",
                {
                    "t_s": t,
                    "q": q,
                    "pitch_rad": s["pitch_rad"][k],
                    "com_m": s["com_m"][k],
                    "in_stance": bool(s["in_stance"][k]),
                    "contact_points_m": pts,
                    "contact_active": active,
                },
            )
            if k % 2 == 0:
                log.append("estimate", {"t_s": t, "pitch_rad": s["pitch_rad"][k] + 0.004 + 0.003 * rng.normal()})
                log.append(
                    "command",
                    {
                        "t_s": t,
                        "hip_left_ref_rad": q[i_hl],
                        "hip_right_ref_rad": q[i_hr],
                        "tail_ref_rad": q[i_t],
                        "tau_nm": np.zeros(3),
                    },
                )
            st = bool(s["in_stance"][k])
            if st != prev:
                log.event(t, "touchdown" if st else "liftoff", "both")
            prev = st
        log.set_summary(
            {
                "hops": int(np.sum(np.diff(s["in_stance"].astype(int)) == -1)),
                "distance_m": float(s["q"][-1, 0] - s["q"][0, 0]),
            }
        )
    return Path(path)

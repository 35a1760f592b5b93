"""The physics step study: one passive stance of the real robot at several steps dt, errors against a
Richardson extrapolation of the two finest (the contact steps are first order)."""

from __future__ import annotations

import math

from kangaroo_pin.model import KangarooModel
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig
from kangaroo_pin.sim.stance import run_stance

DEFAULT_STEPS_S: tuple[float, ...] = (2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)


def step_study(
    robot: KangarooModel,
    steps_s: tuple[float, ...] = DEFAULT_STEPS_S,
    *,
    speed_m_per_s: float = PAPER_TOUCHDOWN.speed_m_per_s,
    alpha_rad: float = PAPER_TOUCHDOWN.alpha_rad,
    beta_rad: float = PAPER_TOUCHDOWN.beta_rad,
    config: PlantConfig | None = None,
) -> list[dict]:
    """Rows (one per dt, finest last) of stance figures and their relative errors against the extrapolation.

    The stance is passive (drives disabled) from the touchdown condition (V, alpha, beta) at 10 ms before it.
    Errors: |x(dt) - x*| / |x*| with x* = 2 x(dt_min) - x(2 dt_min) (first-order Richardson), or for the lift-off
    velocity the norm of the difference over the norm of x*.
    """
    base = config or PlantConfig(motors_enabled=False)
    rows = []
    for dt in sorted(steps_s, reverse=True):
        plant = Plant(robot, base.with_(dt_s=dt))
        q, v = touchdown_state(robot, speed_m_per_s, alpha_rad, beta_rad, time_before_s=0.01)
        plant.set_state(q, v)
        res = run_stance(plant, touchdown_time_s=0.01)
        rows.append(
            {
                "dt_ms": dt * 1e3,
                "stance_time_s": res.stance_time_s,
                "liftoff_angle_deg": math.degrees(res.liftoff_angle_rad),
                "liftoff_vx_m_per_s": float(res.liftoff_v[0]),
                "liftoff_vz_m_per_s": float(res.liftoff_v[1]),
                "liftoff_pitch_deg": math.degrees(float(res.liftoff_q[2])),
                "max_spring_deflection_deg": math.degrees(res.max_spring_deflection_rad),
            }
        )
    if len(rows) >= 2:
        fine, coarse = rows[-1], rows[-2]
        ext = {k: 2.0 * fine[k] - coarse[k] for k in fine if k != "dt_ms"}
        vnorm = math.hypot(ext["liftoff_vx_m_per_s"], ext["liftoff_vz_m_per_s"])
        for r in rows:
            r["stance_time_rel_err"] = abs(r["stance_time_s"] - ext["stance_time_s"]) / ext["stance_time_s"]
            r["liftoff_angle_rel_err"] = abs(r["liftoff_angle_deg"] - ext["liftoff_angle_deg"]) / abs(
                ext["liftoff_angle_deg"]
            )
            r["liftoff_velocity_rel_err"] = (
                math.hypot(
                    r["liftoff_vx_m_per_s"] - ext["liftoff_vx_m_per_s"],
                    r["liftoff_vz_m_per_s"] - ext["liftoff_vz_m_per_s"],
                )
                / vnorm
            )
            r["liftoff_pitch_err_deg"] = abs(r["liftoff_pitch_deg"] - ext["liftoff_pitch_deg"])
    return rows


__all__ = ["step_study", "DEFAULT_STEPS_S"]

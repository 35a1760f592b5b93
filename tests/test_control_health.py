"""The controller with a faulty estimate: its clock, its phase without an IMU, the authority the estimate's health
leaves it, and closed-loop runs through the link faults of the catalogue; the run log's health channel."""

from __future__ import annotations

import dataclasses
import math

import pytest

from kangaroo_pin.control.controller import Controller
from kangaroo_pin.control.phase import FLIGHT, STANCE, PhaseDetector, PhaseDetectorConfig
from kangaroo_pin.estimation import PitchEstimate
from kangaroo_pin.estimation.health import Health
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.fault_study import closed_loop_fault_run, fault_catalogue
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sim.backend_sim import SimBackend, default_sensor_config
from kangaroo_pin.sim.sensors import FaultConfig

G = 9.81


def test_phase_runs_on_the_measured_timing_without_an_imu():
    det = PhaseDetector(PhaseDetectorConfig(), expected_stance_s=0.1, expected_flight_s=0.2, t0_s=0.0)
    t, dt = 0.0, 0.002
    events = []

    def feed(until, f):
        nonlocal t
        while t < until - 1e-9:
            t += dt
            ev = det.update(t, f)
            if ev:
                events.append(ev)

    feed(0.21, 0.0)  # flight, measured by the accelerometer
    feed(0.36, 3 * G)  # stance: 0.15 s, longer than the database's 0.1 s
    feed(0.40, 0.0)
    assert [e.kind for e in events] == ["touchdown", "liftoff"] and not any(e.timed for e in events)
    stance_measured = events[1].t_s - events[0].t_s
    assert det.measured_stance_s == pytest.approx(stance_measured)
    flight_start = events[1].t_s
    feed(1.2, None)  # the IMU is gone: the phases follow the measured durations
    timed = events[2:]
    assert all(e.timed for e in timed)
    assert timed[0].kind == "touchdown" and timed[0].t_s == pytest.approx(flight_start + det.measured_flight_s)
    assert timed[1].t_s - timed[0].t_s == pytest.approx(stance_measured)
    assert det.phase in (FLIGHT, STANCE)


@pytest.fixture(scope="module")
def controller():
    return Controller()


def _estimate(level, reasons, flags=()):
    return PitchEstimate(
        t_s=0.0, pitch_rad=0.0, pitch_rate_rad_per_s=0.0, health=Health(level, tuple(reasons)), flags=frozenset(flags)
    )


def test_the_health_sets_the_authority(controller):
    h = controller.config.health
    assert controller.health_authority(_estimate("ok", ())) == 1.0
    assert controller.health_authority(_estimate("degraded", ("initialising",))) == 1.0  # the start, as tuned
    assert controller.health_authority(_estimate("degraded", ("ir_front_frozen",))) == h.degraded_authority
    missing = _estimate("degraded", ("imu_missing",), flags=("imu_missing",))
    assert controller.health_authority(missing) == h.imu_missing_authority


@pytest.mark.parametrize(
    "case",
    [
        "stamp_jump_forward_1000s",
        "stamp_jump_back_0p5s",
        "duplicate_sample",
        "gyro_spike_overflow",
        "accel_spike_extreme",
    ],
)
def test_the_closed_loop_runs_through_link_faults(case):
    """A glitched stamp, a duplicated packet or an impossible reading changes nothing the robot does: it completes
    its strides and the estimate is back within 1 deg 0.5 s after the fault."""
    fault = {c.name: c for c in fault_catalogue(1.5)}[case]
    r = closed_loop_fault_run(fault, seed=3, strides=10)
    assert r.outcome == "completed", r.failure_cause
    assert r.late_error_deg < 1.0


def test_the_run_log_records_the_estimators_health(tmp_path):
    sensors = dataclasses.replace(default_sensor_config(), faults=(FaultConfig("imu", "dropout", 1.0, 1.1),))

    def factory(sim_cfg, robot, terrain):
        return SimBackend(dataclasses.replace(sim_cfg, sensors=sensors), robot=robot, terrain=terrain)

    res = run_experiment(ExperimentConfig(strides=6, seed=2), tmp_path / "run", progress=False, backend_factory=factory)
    log = read_run_log(tmp_path / "run")
    health = log.channel("estimate")["health"]
    t = log.channel("estimate")["t_s"]
    assert set(health.tolist()) <= {0, 1, 2}
    assert (health[(t > 1.004) & (t < 1.1)] == 1).all()  # degraded while the IMU is missing (rows: after the step)
    assert (health[t > 1.5] == 0).all()
    kinds = [(k, d) for _, k, d in log.events() if k == "estimator_health"]
    assert any(d.startswith("degraded") and "imu_missing" in d for _, d in kinds)
    est = res.summary()["estimator"]
    assert est["health_ticks"]["imu_missing"] >= 45
    assert math.isfinite(res.pitch_rms_deg)


def test_a_touchdown_needs_the_ground_within_reach():
    """A touchdown-level specific force 3 cm above the touchdown height (a leg swing's shake) is not a touchdown;
    the same force with the IMU at its touchdown height is (and an unknown height does not block it)."""
    cfg = PhaseDetectorConfig()
    for above, expected in ((0.03, None), (0.0, "touchdown"), (None, "touchdown")):
        det = PhaseDetector(cfg, expected_stance_s=0.1, expected_flight_s=0.2, t0_s=0.0)
        events = [det.update(0.1 + k * 0.002, 3 * G, above) for k in range(5)]
        kinds = [e.kind for e in events if e is not None]
        assert kinds == ([] if expected is None else [expected]), (above, kinds)

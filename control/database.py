"""The offline gait database (Sections II-III): per touchdown condition, the leg and tail trajectories to play.

For each touchdown condition (V_amp, alpha, beta) on a grid, the builder runs one R-SLIP stride and stores the
paper's ten scalars -- the leg's stance quintic a0..a5, stance time, flight time, lift-off angle, landing angle --
plus the tail's flight quintic b0..b5 from the Pinocchio tail law, the fit residuals, and the status of the
condition (ok, or why not: the stride fails, the leg cannot return in the flight time, the tail would leave its
stops). Conditions are never clipped silently.

**Which hip angle**: the quintics describe joint angles relative to the body, as the motors see them, for the
body pitch at its target (0): hip angle q_hip = zeta/2 - theta - pitch, with theta the R-SLIP rod angle of
Eq. (1) (docs/rslip.md; the angle conventions in docs/architecture.md). Time runs from touchdown (leg) or lift-off
(tail).

**File format** (``kangaroo-gait-db``, version 2): a zip (``.npz``) holding ``meta.json`` and one ``.npy`` per
array, written with fixed zip timestamps so the same build is the same file bit for bit. ``meta.json`` holds the
format name and version, the software version, the R-SLIP and robot parameters and build settings it was built
from, the grid, each array's dtype and shape, and the SHA-256 of the arrays' bytes and of every other entry of
``meta.json`` (version 1 covered only the arrays and causes). :func:`load_database` rejects another format or
version, different parameters, arrays whose shapes disagree with the grid, malformed metadata, or a checksum that
does not match, each with a DatabaseError.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import multiprocessing as mp
import os
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from kangaroo_pin import __version__
from kangaroo_pin.control.tail_law import tail_flight_trajectory
from kangaroo_pin.control.trajectories import (
    FlightProfileSettings,
    LegFlightProfile,
    Quintic,
    TailStanceProfile,
    fit_quintic,
)
from kangaroo_pin.errors import DatabaseError, KangarooError, ParameterError
from kangaroo_pin.model import load_robot
from kangaroo_pin.params import RobotParams, RSlipParams
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN

FORMAT_NAME = "kangaroo-gait-db"
FORMAT_VERSION = 2
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class Status:
    """Status codes of a database condition."""

    OK = 0
    STRIDE_FAILED = 1
    LEG_PROFILE_INFEASIBLE = 2
    TAIL_OUT_OF_RANGE = 3
    NAMES = {0: "ok", 1: "stride failed", 2: "leg cannot return in the flight time", 3: "tail leaves its stops"}


@dataclass(frozen=True)
class BuildSettings:
    """What, besides the parameters, a database build depends on (stored in the file)."""

    flight_profile: FlightProfileSettings = field(default_factory=FlightProfileSettings)
    tail_start_rad: float = math.radians(45.0)  # tail angle at lift-off: the stance return brings it here
    tail_margin_rad: float = math.radians(2.0)  # keep this far from the stops
    tail_stance_slow_fraction: float = 0.25
    tail_steps: int = 100
    pitch_target_rad: float = 0.0


DEFAULT_SPEEDS: tuple[float, float, float] = (1.0, 2.5, 0.1)  # start, stop, step [m/s]
DEFAULT_ALPHAS_DEG: tuple[float, float, float] = (20.0, 70.0, 2.0)  # [deg]
DEFAULT_BETAS_DEG: tuple[float, float, float] = (40.0, 80.0, 2.0)  # [deg]


@dataclass(frozen=True)
class Grid:
    """The touchdown conditions: all combinations of the three axes [m/s, rad, rad] (ascending)."""

    speed_m_per_s: tuple[float, ...]
    alpha_rad: tuple[float, ...]
    beta_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("speed_m_per_s", "alpha_rad", "beta_rad"):
            axis = np.asarray(getattr(self, name), dtype=float)
            if axis.ndim != 1 or len(axis) < 1 or not np.all(np.isfinite(axis)):
                raise ParameterError(f"grid axis {name} must be a non-empty list of finite numbers")
            if len(axis) > 1 and not np.all(np.diff(axis) > 0):
                raise ParameterError(f"grid axis {name} must be strictly ascending")

    @classmethod
    def default(cls) -> Grid:
        """V 1.0..2.5 m/s step 0.1, alpha 20..70 deg step 2, beta 40..80 deg step 2: 8,736 conditions.

        The paper's condition (1.5 m/s, 44 deg, 58 deg) is a grid point."""
        return cls.from_ranges(DEFAULT_SPEEDS, DEFAULT_ALPHAS_DEG, DEFAULT_BETAS_DEG)

    @classmethod
    def from_ranges(
        cls,
        speed: tuple[float, float, float],
        alpha_deg: tuple[float, float, float],
        beta_deg: tuple[float, float, float],
    ) -> Grid:
        """Axes from (start, stop, step) triples, stop included; angles in degrees (the CLI's units)."""

        def axis(a, b, s):
            if not (s > 0 and b >= a):
                raise ParameterError(f"grid range ({a}, {b}, {s}) needs stop >= start and step > 0")
            n = int(round((b - a) / s)) + 1
            return [round(a + i * s, 10) for i in range(n)]

        return cls(
            tuple(axis(*speed)),
            tuple(math.radians(x) for x in axis(*alpha_deg)),
            tuple(math.radians(x) for x in axis(*beta_deg)),
        )

    @property
    def shape(self) -> tuple[int, int, int]:
        return len(self.speed_m_per_s), len(self.alpha_rad), len(self.beta_rad)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def condition(self, flat_index: int) -> tuple[float, float, float]:
        i, j, k = np.unravel_index(flat_index, self.shape)
        return self.speed_m_per_s[i], self.alpha_rad[j], self.beta_rad[k]


# ---------------------------------------------------------------- one condition
ARRAY_FIELDS: tuple[str, ...] = (
    "status",
    "leg_coeffs",
    "stance_time_s",
    "flight_time_s",
    "liftoff_angle_rad",
    "landing_angle_rad",
    "tail_coeffs",
    "leg_fit_residual_rad",
    "tail_fit_residual_rad",
    "tail_min_rad",
    "tail_max_rad",
    "next_alpha_rad",
    "mean_forward_speed_m_per_s",
    "apex_height_m",
)


def hip_angle_from_rod_angle(theta_rad: np.ndarray | float, zeta_rad: float, pitch_rad: float = 0.0):
    """Hip joint angle (relative to the body) for the R-SLIP rod angle theta at body pitch [rad]."""
    return 0.5 * zeta_rad - np.asarray(theta_rad) - pitch_rad


def build_condition(
    speed: float, alpha: float, beta: float, robot, rslip: RSlipParams, settings: BuildSettings
) -> dict:
    """Everything the database stores for one touchdown condition (NaN where it does not apply)."""
    from kangaroo_pin.rslip import stride  # build-only: the R-SLIP package loads scipy.optimize (~0.4 s)

    nan = math.nan
    out = {"status": Status.OK, "cause": "", "leg_coeffs": [nan] * 6, "tail_coeffs": [nan] * 6}
    for name in ARRAY_FIELDS:
        out.setdefault(name, nan)
    out["landing_angle_rad"] = beta
    res = stride(speed, alpha, beta, rslip, history=True)
    if not res.ok:
        out.update(status=Status.STRIDE_FAILED, cause=res.cause.value)
        return out
    out.update(
        stance_time_s=res.stance_time_s,
        flight_time_s=res.flight_time_s,
        liftoff_angle_rad=res.liftoff_angle_rad,
        next_alpha_rad=res.next_alpha_rad,
        mean_forward_speed_m_per_s=res.mean_forward_speed_m_per_s,
        apex_height_m=res.apex_height_m,
    )
    if res.t_s is None or res.theta_rad is None or res.theta_dot_rad_per_s is None:  # history=True gives them
        raise DatabaseError(f"the R-SLIP stride at V = {speed} m/s returned no stance history to fit")
    q_hip = hip_angle_from_rod_angle(res.theta_rad, rslip.zeta_rad, settings.pitch_target_rad)
    qd_hip = -np.asarray(res.theta_dot_rad_per_s)
    # the quintic meets the R-SLIP's touchdown angle and rate exactly (the landing angle is beta); the flight
    # profile starts from the quintic's own lift-off angle and rate, so the stride is C1 throughout
    leg_q, leg_res = fit_quintic(res.t_s, q_hip, start=(q_hip[0], qd_hip[0]))
    out.update(leg_coeffs=list(leg_q.coeffs), leg_fit_residual_rad=leg_res)
    try:
        leg = LegFlightProfile(
            q_lo=leg_q.position(leg_q.duration_s),
            qd_lo=leg_q.velocity(leg_q.duration_s),
            q_td=leg_q.position(0.0),
            qd_td=leg_q.velocity(0.0),
            flight_time_s=res.flight_time_s,
            settings=settings.flight_profile,
        )
    except KangarooError as exc:
        out.update(status=Status.LEG_PROFILE_INFEASIBLE, cause=str(exc))
        return out
    tail = tail_flight_trajectory(
        robot,
        leg,
        tail_start_rad=settings.tail_start_rad,
        pitch_target_rad=settings.pitch_target_rad,
        steps=settings.tail_steps,
    )
    stance = TailStanceProfile(
        tail.quintic.position(tail.quintic.duration_s),
        tail.quintic.velocity(tail.quintic.duration_s),
        settings.tail_start_rad,
        res.stance_time_s,
        settings.tail_stance_slow_fraction,
    )
    lo = min(tail.range_rad[0], stance.range_rad[0])
    hi = max(tail.range_rad[1], stance.range_rad[1])
    out.update(
        tail_coeffs=list(tail.quintic.coeffs),
        tail_fit_residual_rad=tail.fit_residual_rad,
        tail_min_rad=lo,
        tail_max_rad=hi,
    )
    low_stop = robot.params.tail_lower_limit_rad + settings.tail_margin_rad
    high_stop = robot.params.tail_upper_limit_rad - settings.tail_margin_rad
    if lo < low_stop or hi > high_stop:
        out.update(
            status=Status.TAIL_OUT_OF_RANGE,
            cause=f"tail would reach [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg; allowed "
            f"[{math.degrees(low_stop):.1f}, {math.degrees(high_stop):.1f}] deg",
        )
    return out


# ---------------------------------------------------------------- the database object
@dataclass(frozen=True)
class GaitEntry:
    """What the controller plays for one touchdown condition (angles relative to the body) [SI]."""

    speed_m_per_s: float
    alpha_rad: float
    beta_rad: float
    leg_stance: Quintic
    tail_flight: Quintic
    stance_time_s: float
    flight_time_s: float
    liftoff_angle_rad: float
    landing_angle_rad: float
    next_alpha_rad: float
    mean_forward_speed_m_per_s: float
    apex_height_m: float
    settings: BuildSettings

    def leg_flight(self) -> LegFlightProfile:
        """The leg's flight profile, continuous with the end and the start of the stance quintic."""
        q = self.leg_stance
        return LegFlightProfile(
            q.position(q.duration_s),
            q.velocity(q.duration_s),
            q.position(0.0),
            q.velocity(0.0),
            self.flight_time_s,
            self.settings.flight_profile,
        )

    def tail_stance(self) -> TailStanceProfile:
        """The tail's stance return, continuous with the end of its flight quintic."""
        q = self.tail_flight
        return TailStanceProfile(
            q.position(q.duration_s),
            q.velocity(q.duration_s),
            self.settings.tail_start_rad,
            self.stance_time_s,
            self.settings.tail_stance_slow_fraction,
        )

    @property
    def period_s(self) -> float:
        return self.stance_time_s + self.flight_time_s


LookupMode = Literal["exact", "nearest", "interpolate"]


@dataclass(frozen=True)
class GaitDatabase:
    """A built gait database: the grid, per-condition arrays (grid-shaped), causes, and what it was built from."""

    grid: Grid
    arrays: dict[str, np.ndarray]
    causes: tuple[str, ...]
    rslip_params: RSlipParams
    robot_params: RobotParams
    settings: BuildSettings
    software_version: str
    source_path: str = field(default="", compare=False)
    """The file it was loaded from (absolute; "" for a database built in memory): run logs record it."""
    file_sha256: str = field(default="", compare=False)
    """The SHA-256 of that file's bytes as loaded ("" for a database built in memory)."""

    # ---------------------------------------------------------- queries
    @property
    def feasible(self) -> np.ndarray:
        return self.arrays["status"] == Status.OK

    def coverage(self) -> dict[str, tuple[float, float]]:
        g = self.grid
        return {
            "speed_m_per_s": (g.speed_m_per_s[0], g.speed_m_per_s[-1]),
            "alpha_deg": (math.degrees(g.alpha_rad[0]), math.degrees(g.alpha_rad[-1])),
            "beta_deg": (math.degrees(g.beta_rad[0]), math.degrees(g.beta_rad[-1])),
        }

    def status_counts(self) -> dict[str, int]:
        s = self.arrays["status"].ravel()
        return {Status.NAMES[c]: int(np.sum(s == c)) for c in sorted(Status.NAMES)}

    def _entry_at(self, idx: tuple[int, int, int]) -> GaitEntry:
        a = self.arrays
        status = int(a["status"][idx])
        if status != Status.OK:
            v, al, be = self.grid.speed_m_per_s[idx[0]], self.grid.alpha_rad[idx[1]], self.grid.beta_rad[idx[2]]
            flat = int(np.ravel_multi_index(idx, self.grid.shape))
            raise DatabaseError(
                f"condition V = {v:.3f} m/s, alpha = {math.degrees(al):.2f} deg, beta = {math.degrees(be):.2f} deg "
                f"is not playable: {Status.NAMES[status]} ({self.causes[flat]})"
            )
        g = self.grid
        return self._make_entry(
            g.speed_m_per_s[idx[0]], g.alpha_rad[idx[1]], g.beta_rad[idx[2]], {k: a[k][idx] for k in ARRAY_FIELDS}
        )

    def _make_entry(self, v: float, al: float, be: float, rec: dict) -> GaitEntry:
        return GaitEntry(
            v,
            al,
            be,
            Quintic(_coeffs6(rec["leg_coeffs"]), float(rec["stance_time_s"])),
            Quintic(_coeffs6(rec["tail_coeffs"]), float(rec["flight_time_s"])),
            float(rec["stance_time_s"]),
            float(rec["flight_time_s"]),
            float(rec["liftoff_angle_rad"]),
            float(rec["landing_angle_rad"]),
            float(rec["next_alpha_rad"]),
            float(rec["mean_forward_speed_m_per_s"]),
            float(rec["apex_height_m"]),
            self.settings,
        )

    def lookup(
        self,
        speed_m_per_s: float,
        alpha_rad: float,
        beta_rad: float,
        mode: LookupMode = "interpolate",
        *,
        clamp: bool = False,
    ) -> GaitEntry:
        """The entry for a touchdown condition.

        Args:
            mode: ``"exact"`` (the condition must be a grid point), ``"nearest"`` (nearest grid point, in units
                of each axis' grid step), or ``"interpolate"`` (trilinear between the 8 surrounding grid points,
                which must all be playable; quintics are blended in normalised time).
            clamp: outside the covered range, clamp to it instead of raising.
        Raises:
            DatabaseError: outside the covered range (naming it), not a grid point (exact), or not playable.
        """
        x = self._covered_condition(speed_m_per_s, alpha_rad, beta_rad, clamp)
        axes = [np.asarray(a) for a in (self.grid.speed_m_per_s, self.grid.alpha_rad, self.grid.beta_rad)]
        names = ("speed", "alpha", "beta")
        if mode == "exact":
            exact: list[int] = []
            for d, axis in enumerate(axes):
                i = int(np.argmin(np.abs(axis - x[d])))
                if abs(axis[i] - x[d]) > 1e-9:
                    raise DatabaseError(
                        f"{names[d]} = {_fmt(d, x[d])} is not a grid point (nearest {_fmt(d, axis[i])});"
                        " use mode='nearest' or 'interpolate'"
                    )
                exact.append(i)
            return self._entry_at((exact[0], exact[1], exact[2]))
        if mode == "nearest":
            near = [int(np.argmin(np.abs(axis - x[d]))) for d, axis in enumerate(axes)]
            return self._entry_at((near[0], near[1], near[2]))
        if mode != "interpolate":
            raise DatabaseError(f"mode = {mode!r}; valid modes: 'exact', 'nearest', 'interpolate'")
        return self._interpolated(x, axes)

    def _covered_condition(self, speed_m_per_s: float, alpha_rad: float, beta_rad: float, clamp: bool) -> np.ndarray:
        """(speed, alpha, beta) checked finite and inside the grid's coverage (clamped to it with ``clamp``)."""
        x = np.array([speed_m_per_s, alpha_rad, beta_rad], dtype=float)
        if not np.all(np.isfinite(x)):
            raise DatabaseError(f"condition {x.tolist()} must be finite")
        axes = [np.asarray(a) for a in (self.grid.speed_m_per_s, self.grid.alpha_rad, self.grid.beta_rad)]
        names = ("speed", "alpha", "beta")
        for d, (axis, name) in enumerate(zip(axes, names)):
            if not axis[0] - 1e-12 <= x[d] <= axis[-1] + 1e-12:
                if clamp:
                    x[d] = min(max(x[d], axis[0]), axis[-1])
                else:
                    cov = self.coverage()
                    raise DatabaseError(
                        f"{name} = {_fmt(d, x[d])} is outside the database's coverage: speed "
                        f"{cov['speed_m_per_s'][0]}..{cov['speed_m_per_s'][1]} m/s, alpha {cov['alpha_deg'][0]:.1f}.."
                        f"{cov['alpha_deg'][1]:.1f} deg, beta {cov['beta_deg'][0]:.1f}..{cov['beta_deg'][1]:.1f} deg "
                        "(pass clamp=True to clamp)"
                    )
        return x

    def _interpolated(self, x: np.ndarray, axes: list[np.ndarray]) -> GaitEntry:
        """Trilinear blend of the (up to 8) playable grid points around ``x``; quintics in normalised time."""
        lo_idx, weights = [], []
        for d, axis in enumerate(axes):
            if len(axis) == 1:
                lo_idx.append(0)
                weights.append(0.0)
                continue
            i = int(np.clip(np.searchsorted(axis, x[d], side="right") - 1, 0, len(axis) - 2))
            lo_idx.append(i)
            weights.append(float((x[d] - axis[i]) / (axis[i + 1] - axis[i])))
        corners, cw = [], []
        for di in (0, 1):
            for dj in (0, 1):
                for dk in (0, 1):
                    w = (
                        (weights[0] if di else 1 - weights[0])
                        * (weights[1] if dj else 1 - weights[1])
                        * (weights[2] if dk else 1 - weights[2])
                    )
                    if w <= 1e-12:
                        continue
                    idx = (
                        min(lo_idx[0] + di, len(axes[0]) - 1),
                        min(lo_idx[1] + dj, len(axes[1]) - 1),
                        min(lo_idx[2] + dk, len(axes[2]) - 1),
                    )
                    corners.append(idx)
                    cw.append(w)
        bad = [c for c in corners if self.arrays["status"][c] != Status.OK]
        if bad:
            txt = ", ".join(
                f"({self.grid.speed_m_per_s[c[0]]:.2f} m/s, {math.degrees(self.grid.alpha_rad[c[1]]):.1f} deg, "
                f"{math.degrees(self.grid.beta_rad[c[2]]):.1f} deg: {Status.NAMES[int(self.arrays['status'][c])]})"
                for c in bad
            )
            raise DatabaseError(
                f"cannot interpolate at V = {x[0]:.3f} m/s, alpha = {math.degrees(x[1]):.2f} deg, "
                f"beta = {math.degrees(x[2]):.2f} deg: neighbouring conditions are not playable: {txt}"
            )
        rec: dict = {}
        for key in (
            "stance_time_s",
            "flight_time_s",
            "liftoff_angle_rad",
            "landing_angle_rad",
            "next_alpha_rad",
            "mean_forward_speed_m_per_s",
            "apex_height_m",
        ):
            rec[key] = sum(w * float(self.arrays[key][c]) for c, w in zip(corners, cw))
        rec["landing_angle_rad"] = float(x[2])
        for key, dur in (("leg_coeffs", "stance_time_s"), ("tail_coeffs", "flight_time_s")):
            # blend in normalised time s = t / T: c_s[k] = c[k] T^k, then back with the blended T
            powers = np.arange(6)
            cs = sum(
                w * np.asarray(self.arrays[key][c]) * float(self.arrays[dur][c]) ** powers for c, w in zip(corners, cw)
            )
            rec[key] = cs / rec[dur] ** powers
        return self._make_entry(float(x[0]), float(x[1]), float(x[2]), rec)

    def cause_at(self, speed_m_per_s: float, alpha_rad: float, beta_rad: float) -> str:
        """Status and cause of the nearest grid point (for reports)."""
        axes = [np.asarray(a) for a in (self.grid.speed_m_per_s, self.grid.alpha_rad, self.grid.beta_rad)]
        idx = tuple(int(np.argmin(np.abs(axis - v))) for axis, v in zip(axes, (speed_m_per_s, alpha_rad, beta_rad)))
        flat = int(np.ravel_multi_index(idx, self.grid.shape))
        return f"{Status.NAMES[int(self.arrays['status'][idx])]}" + (
            f": {self.causes[flat]}" if self.causes[flat] else ""
        )


def _fmt(axis: int, value: float) -> str:
    return f"{value:.3f} m/s" if axis == 0 else f"{math.degrees(value):.2f} deg"


# ---------------------------------------------------------------- building
_WORKER: dict = {}


def _init_worker(rslip: RSlipParams, robot_params: RobotParams, settings: BuildSettings, urdf_path: str | None) -> None:
    _WORKER.update(rslip=rslip, settings=settings, robot=load_robot(urdf_path=urdf_path, params=robot_params))


def _build_chunk(args: tuple[Grid, list[int]]) -> list[tuple[int, dict]]:
    grid, indices = args
    return [
        (i, build_condition(*grid.condition(i), _WORKER["robot"], _WORKER["rslip"], _WORKER["settings"]))
        for i in indices
    ]


def build_database(
    grid: Grid | None = None,
    *,
    robot_params: RobotParams | None = None,
    settings: BuildSettings | None = None,
    workers: int = 1,
    urdf_path: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> GaitDatabase:
    """Build the database over ``grid`` (default :meth:`Grid.default`) with ``workers`` processes.

    The result does not depend on ``workers`` (each condition is computed independently and deterministically).
    ``progress(n)`` is called with the number of conditions finished since the last call.
    """
    grid = grid or Grid.default()
    robot_params = robot_params or RobotParams()
    settings = settings or BuildSettings()
    rslip = robot_params.rslip()
    if workers < 1:
        raise ParameterError(f"workers = {workers}; use 1 or more")
    n = grid.size
    chunk = 48
    chunks = [(grid, list(range(s, min(s + chunk, n)))) for s in range(0, n, chunk)]
    records: list[dict | None] = [None] * n
    if workers == 1:
        _init_worker(rslip, robot_params, settings, urdf_path)
        for c in chunks:
            for i, rec in _build_chunk(c):
                records[i] = rec
            if progress:
                progress(len(c[1]))
    else:
        from kangaroo_pin.rslip import stride  # build-only (see build_condition)

        stride(
            PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad, rslip
        )  # compile the kernels once, before forking
        ctx = mp.get_context("fork" if os.name == "posix" else "spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(rslip, robot_params, settings, urdf_path)) as pool:
            for out in pool.imap_unordered(_build_chunk, chunks):
                for i, rec in out:
                    records[i] = rec
                if progress:
                    progress(len(out))
    done = [r for r in records if r is not None]
    if len(done) != len(records):
        raise DatabaseError(f"{len(records) - len(done)} of {len(records)} conditions were not built")
    arrays: dict[str, np.ndarray] = {}
    for name in ARRAY_FIELDS:
        vals = [r[name] for r in done]
        dtype = np.int8 if name == "status" else np.float64
        a = np.asarray(vals, dtype=dtype)
        arrays[name] = a.reshape(grid.shape + a.shape[1:])
    return GaitDatabase(
        grid,
        arrays,
        tuple(r["cause"] for r in done),
        rslip,
        robot_params,
        settings,
        __version__,
    )


# ---------------------------------------------------------------- file format
def _params_dict(obj) -> dict:
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = _params_dict(v) if dataclasses.is_dataclass(v) else v
    return out


def _checksum(arrays: dict[str, np.ndarray], causes: Sequence[str], meta: dict | None = None) -> str:
    """SHA-256 of the arrays' names, dtypes, shapes and bytes, the causes and (format 2) every other entry of
    ``meta.json`` but the checksum itself, as canonical JSON."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(list(causes)).encode())
    if meta is not None:
        rest = {k: v for k, v in meta.items() if k != "checksum_sha256"}
        h.update(json.dumps(rest, sort_keys=True, separators=(",", ":")).encode())
    return h.hexdigest()


def _meta(db: GaitDatabase) -> dict:
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "software_version": db.software_version,
        "rslip_params": _params_dict(db.rslip_params),
        "robot_params": _params_dict(db.robot_params),
        "settings": _params_dict(db.settings),
        "grid": {
            "speed_m_per_s": list(db.grid.speed_m_per_s),
            "alpha_rad": list(db.grid.alpha_rad),
            "beta_rad": list(db.grid.beta_rad),
        },
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in sorted(db.arrays.items())},
        "causes": list(db.causes),
        "status_names": {str(k): v for k, v in Status.NAMES.items()},
        "units": "SI: m, s, rad; quintic coefficients of powers of t [rad/s^k] with t from touchdown (leg) or "
        "lift-off (tail); joint angles relative to the body",
    }
    # the JSON round trip first: the checksum is of what load_database will read back
    meta = json.loads(json.dumps(meta))
    meta["checksum_sha256"] = _checksum(db.arrays, db.causes, meta)
    return meta


def save_database(db: GaitDatabase, path: str | Path) -> Path:
    """Write ``db`` to ``path`` (deterministic bytes; written to a new temporary file beside it, fsync'd, then
    renamed into place, so a reader never sees half a file).

    Raises:
        DatabaseError: the file cannot be written there (the message names the directory and why).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "xb") as fh:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as z:
                info = zipfile.ZipInfo("meta.json", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(info, json.dumps(_meta(db), indent=1, sort_keys=True))
                for name in sorted(db.arrays):
                    buf = io.BytesIO()
                    np.lib.format.write_array(buf, np.ascontiguousarray(db.arrays[name]), allow_pickle=False)
                    info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                    info.compress_type = zipfile.ZIP_DEFLATED
                    z.writestr(info, buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(path)
    except OSError as exc:
        if tmp.is_file():
            tmp.unlink()
        raise DatabaseError(f"cannot write the database {path}: {exc.strerror or exc}") from None
    return path


def _coeffs6(values: Sequence[float]) -> tuple[float, float, float, float, float, float]:
    """A quintic's six coefficients as floats (DatabaseError if there are not six)."""
    c = [float(x) for x in values]
    if len(c) != 6:
        raise DatabaseError(f"a quintic needs 6 coefficients; the database holds {len(c)}")
    return (c[0], c[1], c[2], c[3], c[4], c[5])


def _dataclass_from(cls, d: dict):
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in d:
            v = d[f.name]
            factory = f.default_factory
            if factory is not dataclasses.MISSING and dataclasses.is_dataclass(default := factory()):
                v = _dataclass_from(type(default), v)
            kwargs[f.name] = v
    return cls(**kwargs)


def load_database(
    path: str | Path,
    *,
    expected_robot_params: RobotParams | None = RobotParams(),
    expected_settings: BuildSettings | None = None,
) -> GaitDatabase:
    """Read a database file and check it.

    Args:
        expected_robot_params: the robot the caller will run (default: the shipped defaults); the file must have
            been built for exactly these parameters. ``None`` skips the check.
        expected_settings: if given, the build settings must match too.
    Raises:
        DatabaseError: not a database, another format version, different parameters, metadata or arrays that do
            not fit together, or corrupted (checksum over the arrays and the metadata).
    """
    path = Path(path)
    meta, arrays = _read_file(path)
    causes = tuple(meta["causes"])
    if _checksum(arrays, causes, meta) != meta["checksum_sha256"]:
        raise DatabaseError(f"{path}: checksum mismatch: the file is corrupted or was edited (rebuild it)")
    try:
        g = meta["grid"]
        grid = Grid(tuple(g["speed_m_per_s"]), tuple(g["alpha_rad"]), tuple(g["beta_rad"]))
        robot_params = _dataclass_from(RobotParams, meta["robot_params"])
        rslip = _dataclass_from(RSlipParams, meta["rslip_params"])
        settings = _dataclass_from(BuildSettings, meta["settings"])
    except (KangarooError, TypeError, ValueError, AttributeError, KeyError) as exc:
        raise DatabaseError(f"{path}: meta.json's grid or parameters are not valid ({exc})") from None
    _check_arrays(path, arrays, grid, causes)
    if expected_robot_params is not None and robot_params != expected_robot_params:
        diffs = [
            f"{f.name}: file {getattr(robot_params, f.name)!r}, expected {getattr(expected_robot_params, f.name)!r}"
            for f in dataclasses.fields(RobotParams)
            if getattr(robot_params, f.name) != getattr(expected_robot_params, f.name)
        ]
        raise DatabaseError(
            f"{path}: built for different robot parameters ({'; '.join(diffs)}); rebuild it with "
            "`kangaroo database build`"
        )
    if expected_settings is not None and settings != expected_settings:
        raise DatabaseError(f"{path}: built with different build settings ({settings} != {expected_settings})")
    return GaitDatabase(
        grid,
        arrays,
        causes,
        rslip,
        robot_params,
        settings,
        str(meta["software_version"]),
        source_path=str(path.resolve()),
        file_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
    )


_META_TYPES: dict[str, type | tuple[type, ...]] = {
    "format": str,
    "format_version": int,
    "software_version": str,
    "rslip_params": dict,
    "robot_params": dict,
    "settings": dict,
    "grid": dict,
    "arrays": dict,
    "causes": list,
    "checksum_sha256": str,
}


def _read_file(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """meta.json (checked by :func:`_check_meta`) and the arrays it lists, as stored; DatabaseError otherwise."""
    try:
        with zipfile.ZipFile(path) as z:
            meta = json.loads(z.read("meta.json"))
            _check_meta(path, meta)
            arrays = {}
            for name, spec in meta["arrays"].items():
                a = np.lib.format.read_array(io.BytesIO(z.read(f"{name}.npy")), allow_pickle=False)
                if (
                    not isinstance(spec, dict)
                    or str(a.dtype) != spec.get("dtype")
                    or list(a.shape) != spec.get("shape")
                ):
                    raise DatabaseError(
                        f"{path}: array {name} has dtype/shape {a.dtype}/{list(a.shape)}, metadata "
                        f"says {spec}: the file is corrupted"
                    )
                arrays[name] = a
    except FileNotFoundError:
        raise DatabaseError(f"{path}: no such database file") from None
    except IsADirectoryError:
        raise DatabaseError(f"{path}: is a directory, not a database file (.npz)") from None
    except (zipfile.BadZipFile, zlib.error, KeyError, ValueError, OSError, EOFError, UnicodeDecodeError) as exc:
        raise DatabaseError(
            f"{path}: cannot read the database ({type(exc).__name__}: {exc}); the file is corrupted or not a database"
        ) from None
    missing = [f for f in ARRAY_FIELDS if f not in arrays]
    if missing:
        raise DatabaseError(f"{path}: arrays {missing} are missing: the file is corrupted")
    return meta, arrays


def _check_meta(path: Path, meta: object) -> None:
    """DatabaseError unless meta.json is an object of this format and version with every entry of its kind."""
    if not isinstance(meta, dict):
        raise DatabaseError(f"{path}: meta.json must be a JSON object; it is a {type(meta).__name__}")
    if meta.get("format") != FORMAT_NAME:
        raise DatabaseError(f"{path}: not a gait database (format {meta.get('format')!r}, expected {FORMAT_NAME!r})")
    version = meta.get("format_version")
    if type(version) is not int:  # not a bool, a float or a string that looks like one
        raise DatabaseError(f"{path}: format_version {version!r} is not valid; this software reads {FORMAT_VERSION}")
    if version > FORMAT_VERSION:
        raise DatabaseError(
            f"{path}: format version {version} is newer than this software reads "
            f"({FORMAT_VERSION}); upgrade kangaroo-pin or rebuild the database"
        )
    if version != FORMAT_VERSION:
        raise DatabaseError(
            f"{path}: format version {version} is not read any more (format {FORMAT_VERSION} covers meta.json by "
            f"the checksum); rebuild it with `kangaroo database build`"
        )
    wrong = [
        f"{k} ({'missing' if k not in meta else type(meta[k]).__name__})"
        for k, kind in _META_TYPES.items()
        if not isinstance(meta.get(k), kind)
    ]
    if wrong:
        raise DatabaseError(
            f"{path}: meta.json's entries {', '.join(wrong)} are missing or of the wrong kind: the file is corrupted"
        )


_TRAILING_SHAPES: dict[str, tuple[int, ...]] = {"leg_coeffs": (6,), "tail_coeffs": (6,)}


def _check_arrays(path: Path, arrays: dict[str, np.ndarray], grid: Grid, causes: tuple[str, ...]) -> None:
    """DatabaseError unless every array is grid-shaped (the quintics with 6 coefficients) and there is one cause
    per condition."""
    for name in ARRAY_FIELDS:
        want = grid.shape + _TRAILING_SHAPES.get(name, ())
        if arrays[name].shape != want:
            raise DatabaseError(
                f"{path}: array {name} has shape {arrays[name].shape}, but the grid needs {want}: the file is corrupted"
            )
    if len(causes) != grid.size or not all(isinstance(c, str) for c in causes):
        raise DatabaseError(
            f"{path}: {len(causes)} causes for {grid.size} grid conditions (one string each): the file is corrupted"
        )
    unknown = sorted(set(np.unique(arrays["status"]).tolist()) - set(Status.NAMES))
    if unknown:
        raise DatabaseError(f"{path}: status codes {unknown} are not valid (valid: {Status.NAMES})")


def default_database_path() -> Path:
    """The database shipped with the package (package data kangaroo_pin.control/data)."""
    return Path(__file__).resolve().parent / "data" / "default_database.npz"


def load_default_database() -> GaitDatabase:
    path = default_database_path()
    if not path.exists():
        raise DatabaseError(f"the default database {path} is missing; build it with `kangaroo database build`")
    return load_database(path)

"""The gait database: contents, lookup, file format, reproducibility, errors."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from kangaroo_pin.control.database import (
    ARRAY_FIELDS,
    FORMAT_VERSION,
    BuildSettings,
    Grid,
    Status,
    build_condition,
    build_database,
    default_database_path,
    load_database,
    load_default_database,
    save_database,
)
from kangaroo_pin.errors import DatabaseError
from kangaroo_pin.model import load_robot
from kangaroo_pin.params import RobotParams

D = math.radians


@pytest.fixture(scope="module")
def db():
    return load_default_database()


@pytest.fixture(scope="module")
def small_grid():
    return Grid.from_ranges((1.4, 1.6, 0.1), (40.0, 48.0, 4.0), (54.0, 62.0, 4.0))


@pytest.fixture(scope="module")
def small_db(small_grid):
    return build_database(small_grid, workers=1)


def test_default_database_covers_the_required_range(db):
    cov = db.coverage()
    assert cov["speed_m_per_s"][0] <= 1.0 and cov["speed_m_per_s"][1] >= 2.5
    assert cov["alpha_deg"][0] <= 20 and cov["alpha_deg"][1] >= 70
    assert cov["beta_deg"][0] <= 40 and cov["beta_deg"][1] >= 80
    assert db.grid.size >= 2000
    counts = db.status_counts()
    assert counts["ok"] > 1000 and counts["stride failed"] > 0  # failures are recorded, not dropped
    failed = np.flatnonzero(db.arrays["status"].ravel() != Status.OK)
    assert all(db.causes[i] for i in failed), "every unplayable condition names its cause"


def test_default_condition_entry_is_the_rslip_stride_and_fits_well(db):
    from kangaroo_pin.rslip import stride

    e = db.lookup(1.5, D(44), D(58), "exact")
    res = stride(1.5, D(44), D(58), db.rslip_params)
    assert e.stance_time_s == res.stance_time_s and e.flight_time_s == res.flight_time_s
    assert e.liftoff_angle_rad == res.liftoff_angle_rad and e.landing_angle_rad == D(58)
    ok = db.feasible
    # a quintic follows the R-SLIP closely at the default condition and over most of the database; the longest,
    # fastest stances are where it is worst (figures in benchmarks/results/database.json)
    flat = int(np.ravel_multi_index((5, 12, 9), db.grid.shape))
    assert db.grid.condition(flat) == pytest.approx((1.5, D(44), D(58)))
    assert db.arrays["leg_fit_residual_rad"].ravel()[flat] < D(0.1)
    assert np.percentile(db.arrays["leg_fit_residual_rad"][ok], 95) < D(1.0)
    assert np.percentile(db.arrays["leg_fit_residual_rad"][ok], 99) < D(2.0)
    assert np.nanmax(db.arrays["leg_fit_residual_rad"][ok]) < D(4.0)
    assert np.percentile(db.arrays["tail_fit_residual_rad"][ok], 95) < D(1.5)
    assert np.nanmax(db.arrays["tail_fit_residual_rad"][ok]) < D(3.0)
    # the stance quintic starts at the landing angle: hip = beta - pi/2
    assert e.leg_stance.position(0.0) == pytest.approx(D(58) - math.pi / 2, abs=1e-9)


def test_stride_is_continuous_from_stance_through_flight_into_the_next_stance(db):
    e = db.lookup(1.5, D(44), D(58), "exact")
    leg, fl = e.leg_stance, e.leg_flight()
    assert fl.state(0.0)[:2] == pytest.approx((leg.position(leg.duration_s), leg.velocity(leg.duration_s)))
    assert fl.state(fl.flight_time_s)[:2] == pytest.approx((leg.position(0.0), leg.velocity(0.0)))
    tail, st = e.tail_flight, e.tail_stance()
    assert st.state(0.0)[:2] == pytest.approx((tail.position(tail.duration_s), tail.velocity(tail.duration_s)))
    assert st.state(st.stance_time_s)[:2] == pytest.approx((tail.position(0.0), tail.velocity(0.0)), abs=1e-9)


def test_tail_out_of_range_is_marked_not_clipped(db):
    bad = np.argwhere(db.arrays["status"] == Status.TAIL_OUT_OF_RANGE)
    assert len(bad) > 0
    idx = tuple(bad[0])
    p = db.robot_params
    lo, hi = db.arrays["tail_min_rad"][idx], db.arrays["tail_max_rad"][idx]
    assert (
        lo < p.tail_lower_limit_rad + db.settings.tail_margin_rad
        or hi > p.tail_upper_limit_rad - db.settings.tail_margin_rad
    )
    with pytest.raises(DatabaseError, match="tail leaves its stops"):
        db.lookup(db.grid.speed_m_per_s[idx[0]], db.grid.alpha_rad[idx[1]], db.grid.beta_rad[idx[2]], "exact")
    # every playable condition stays inside the stops
    ok = db.feasible
    assert np.all(db.arrays["tail_min_rad"][ok] >= p.tail_lower_limit_rad)
    assert np.all(db.arrays["tail_max_rad"][ok] <= p.tail_upper_limit_rad)


def test_lookup_modes(db):
    exact = db.lookup(1.5, D(44), D(58), "exact")
    assert db.lookup(1.5, D(44), D(58), "interpolate").stance_time_s == pytest.approx(exact.stance_time_s, rel=1e-12)
    near = db.lookup(1.52, D(44.6), D(58.4), "nearest")
    assert near.speed_m_per_s == 1.5 and near.alpha_rad == pytest.approx(D(44))
    mid = db.lookup(1.55, D(45), D(59), "interpolate")
    a = db.lookup(1.5, D(44), D(58), "exact").stance_time_s
    b = db.lookup(1.6, D(46), D(60), "exact").stance_time_s
    assert min(a, b) - 1e-3 <= mid.stance_time_s <= max(a, b) + 1e-3
    # interpolation agrees with the R-SLIP at an off-grid point to within a fraction of the grid's variation
    from kangaroo_pin.rslip import stride

    res = stride(1.55, D(45), D(59), db.rslip_params)
    assert mid.stance_time_s == pytest.approx(res.stance_time_s, rel=0.01)
    with pytest.raises(DatabaseError, match="not a grid point"):
        db.lookup(1.55, D(44), D(58), "exact")
    with pytest.raises(DatabaseError, match="outside the database's coverage.*1.0..2.5 m/s"):
        db.lookup(3.0, D(44), D(58))
    assert db.lookup(3.0, D(44), D(58), clamp=True).speed_m_per_s == 2.5
    with pytest.raises(DatabaseError, match="valid modes"):
        db.lookup(1.5, D(44), D(58), "cubic")  # type: ignore[arg-type]
    with pytest.raises(DatabaseError, match="finite"):
        db.lookup(float("nan"), D(44), D(58))


def test_interpolation_refuses_unplayable_neighbours(db):
    bad = np.argwhere(db.arrays["status"] == Status.STRIDE_FAILED)
    ok = db.feasible
    for idx in bad:
        i, j, k = idx
        if j + 1 < db.grid.shape[1] and ok[i, j + 1, k]:
            a = 0.5 * (db.grid.alpha_rad[j] + db.grid.alpha_rad[j + 1])
            with pytest.raises(DatabaseError, match="not playable"):
                db.lookup(db.grid.speed_m_per_s[i], a, db.grid.beta_rad[k])
            return
    pytest.fail("no failed condition next to a playable one: the test would prove nothing")


def test_build_is_reproducible_bit_for_bit_and_independent_of_workers(tmp_path, small_grid, small_db):
    two = build_database(small_grid, workers=2)
    a = save_database(small_db, tmp_path / "a.npz").read_bytes()
    b = save_database(two, tmp_path / "b.npz").read_bytes()
    assert a == b


def test_shipped_database_matches_a_rebuild_of_sampled_conditions(db):
    """The shipped file is what the builder produces (a full rebuild is tests/...::slow; here 25 conditions)."""
    robot = load_robot(params=db.robot_params)
    rng = np.random.default_rng(0)
    flat = rng.choice(db.grid.size, size=25, replace=False)
    for f in flat:
        rec = build_condition(*db.grid.condition(int(f)), robot, db.rslip_params, db.settings)
        idx = np.unravel_index(int(f), db.grid.shape)
        for name in ARRAY_FIELDS:
            stored = db.arrays[name][idx]
            assert np.array_equal(np.asarray(rec[name], dtype=stored.dtype), stored, equal_nan=True), name
        assert rec["cause"] == db.causes[int(f)]


@pytest.mark.slow
def test_full_rebuild_reproduces_the_shipped_file(tmp_path):
    db = build_database(Grid.default(), workers=2)
    assert save_database(db, tmp_path / "d.npz").read_bytes() == default_database_path().read_bytes()


def test_file_round_trip_and_metadata(tmp_path, small_db):
    path = save_database(small_db, tmp_path / "db.npz")
    back = load_database(path)
    assert back.grid == small_db.grid and back.causes == small_db.causes
    for k in small_db.arrays:
        assert np.array_equal(back.arrays[k], small_db.arrays[k], equal_nan=True)
    with zipfile.ZipFile(path) as z:
        import json

        meta = json.loads(z.read("meta.json"))
    assert meta["format_version"] == FORMAT_VERSION and meta["software_version"]
    assert meta["robot_params"]["tail_mass_kg"] == 0.371 and len(meta["checksum_sha256"]) == 64


def _rewrite_meta(src, dst, change):
    import json

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "meta.json":
                meta = json.loads(data)
                change(meta)
                data = json.dumps(meta).encode()
            zout.writestr(item, data)
    return dst


def test_loading_rejects_other_parameters_newer_formats_and_corruption(tmp_path, small_db):
    path = save_database(small_db, tmp_path / "db.npz")
    with pytest.raises(DatabaseError, match="different robot parameters.*tail_mass_kg"):
        load_database(path, expected_robot_params=RobotParams(tail_mass_kg=0.4))
    newer = _rewrite_meta(path, tmp_path / "newer.npz", lambda m: m.update(format_version=FORMAT_VERSION + 1))
    with pytest.raises(DatabaseError, match="newer than this software"):
        load_database(newer)
    wrong = _rewrite_meta(path, tmp_path / "wrong.npz", lambda m: m.update(format="something-else"))
    with pytest.raises(DatabaseError, match="not a gait database"):
        load_database(wrong)
    tampered = _rewrite_meta(path, tmp_path / "tampered.npz", lambda m: m["causes"].__setitem__(0, "edited"))
    with pytest.raises(DatabaseError, match="checksum mismatch"):
        load_database(tampered)
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2 : len(raw) // 2 + 64] = b"\x00" * 64
    (tmp_path / "broken.npz").write_bytes(bytes(raw))
    with pytest.raises(DatabaseError, match="corrupted"):
        load_database(tmp_path / "broken.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(DatabaseError, match="corrupted or not a database"):
        load_database(tmp_path / "text.npz")
    with pytest.raises(DatabaseError, match="no such database"):
        load_database(tmp_path / "missing.npz")


def test_build_settings_are_part_of_the_file(tmp_path, small_db):
    path = save_database(small_db, tmp_path / "db.npz")
    assert load_database(path).settings == BuildSettings()
    with pytest.raises(DatabaseError, match="build settings"):
        load_database(path, expected_settings=BuildSettings(tail_start_rad=0.7))


def test_cli_show_json_and_errors(capsys):
    import json

    from kangaroo_pin.cli import main

    assert main(["database", "show", "--speed", "1.5", "--alpha", "44", "--beta", "58", "--json"]) == 0
    fig = json.loads(capsys.readouterr().out)
    assert fig["stance_time_s"] == pytest.approx(0.1439, abs=1e-3) and fig["landing_angle_deg"] == pytest.approx(58)
    assert main(["database", "show", "--speed", "9", "--json"]) == 2
    assert "outside the database's coverage" in capsys.readouterr().err


def test_cli_plot_writes_figures(tmp_path, capsys):
    from kangaroo_pin.cli import main

    assert main(["database", "plot", "--out-dir", str(tmp_path)]) == 0
    for name in ("fig4_leg.png", "fig6_tail.png"):
        assert (tmp_path / name).stat().st_size > 10_000

"""The run log's fast record path (``_Channel.check_fast``, the known-channel branch of ``RunLogWriter.append``,
the pending rows kept by field) against its readable reference, ``_Channel.check``: whenever the fast path takes a
record it gives exactly the values the reference keeps; every other record goes to the reference (which converts
or refuses it); and a log written through both reads back the same."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.runlog import RunLogSchemaError, RunLogWriter, read_run_log

FIRST = {
    "t_s": 0.0,
    "x": 1.5,
    "flag": True,
    "n": 3,
    "name": "a",
    "q": np.zeros(3),
    "mask": np.zeros(2, dtype=bool),
    "ids": np.zeros(2, dtype=np.int64),
}


def _variants(t: float) -> list[dict]:
    """Records the fast path takes (exact types) and ones it must hand to the reference (conversions)."""
    exact = {
        "t_s": t,
        "x": np.float64(2.5),
        "flag": np.bool_(False),
        "n": 4,
        "name": "b",
        "q": np.arange(3.0),
        "mask": np.array([True, False]),
        "ids": np.array([1, 2], dtype=np.int64),
    }
    reordered = dict(reversed(list(exact.items())))
    converted = exact | {"x": 3, "q": [1, 2, 3], "ids": np.array([1, 2], dtype=np.int32), "flag": 1.0}
    zero_d = exact | {"x": np.array(4.0)}
    return [exact, reordered, converted, zero_d]


def test_fast_path_keeps_what_the_reference_keeps(tmp_path):
    with RunLogWriter(tmp_path / "a.h5", {}) as w:
        w.append("c", FIRST)
        ch = w._channels["c"]
        for i, rec in enumerate(_variants(1.0)):
            last = ch.last_t
            fast = ch.check_fast(rec)
            ch.last_t = last
            ref = list(ch.check(rec).values())
            if fast is not None:
                assert len(fast) == len(ref) and all(a is b for a, b in zip(fast, ref)), i
        assert ch.check_fast(_variants(2.0)[0]) is not None  # exact types: taken
        assert ch.check_fast(_variants(3.0)[2]) is None  # conversions: the reference's
        assert ch.check_fast(_variants(4.0)[0] | {"t_s": math.nan}) is None


def test_a_log_through_both_paths_reads_back_the_same(tmp_path):
    path = tmp_path / "b.h5"
    with RunLogWriter(path, {}, flush_every=3) as w:
        w.append("c", FIRST)
        for k in range(10):
            for rec in _variants(1.0 + k):
                w.append("c", rec)
    log = read_run_log(path).channel("c")
    assert len(log["t_s"]) == 41
    assert log["x"].tolist()[1:5] == [2.5, 2.5, 3.0, 4.0]
    assert log["q"][3].tolist() == [1.0, 2.0, 3.0] and log["ids"][3].tolist() == [1, 2]
    assert log["flag"].tolist()[1:5] == [False, False, True, False]
    assert log["name"][1] in ("b", b"b")


def test_the_fast_path_refuses_what_the_reference_refuses(tmp_path):
    with RunLogWriter(tmp_path / "c.h5", {}) as w:
        w.append("c", FIRST)
        with pytest.raises(RunLogSchemaError, match="must not decrease"):
            w.append("c", _variants(-1.0)[0])
        with pytest.raises(RunLogSchemaError, match="expected shape"):
            w.append("c", _variants(1.0)[0] | {"q": np.zeros(4)})
        with pytest.raises(RunLogSchemaError, match="missing"):
            w.append("c", {k: v for k, v in _variants(1.0)[0].items() if k != "x"})
        w.append("c", _variants(1.0)[0])
        assert w._channels["c"].n_pending == 2

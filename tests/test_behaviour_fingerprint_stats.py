"""benchmarks/behaviour_fingerprint.py's statistical comparison: unchanged samples pass, a lost completion or a
median moved beyond the seed-to-seed spread is flagged, a move within it is not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from benchmark_module import load_benchmark  # tests/ is on sys.path (rootdir conftest)

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _fingerprint_module():
    return load_benchmark("behaviour_fingerprint")


_fp = _fingerprint_module()
statistical_comparison, statistical_report = _fp.statistical_comparison, _fp.statistical_report


def _runs(rms: np.ndarray, completed: int, case: str = "closed-loop", speed: float = 1.0) -> list[dict]:
    return [
        {
            "case": case,
            "seed": i,
            "completed": i < completed,
            "failure_cause": None if i < completed else "body pitch beyond 45 deg",
            "qp_failures": 0,
            "pitch_rms_deg": float(r),
            "forward_speed_m_per_s": speed + 0.01 * float(r),
        }
        for i, r in enumerate(rms)
    ]


def test_statistical_comparison_flags_only_changes_beyond_the_spread() -> None:
    rng = np.random.default_rng(18)
    before = rng.normal(0.6, 0.1, 10)
    other_seeds = rng.normal(0.6, 0.1, 10)  # another sample of the same behaviour
    same = statistical_comparison(_runs(before, 10), _runs(other_seeds, 10))
    assert same[0]["flags"] == [] and same[0]["completed"] == [10, 10]
    lost = statistical_comparison(_runs(before, 10), _runs(other_seeds, 7))
    assert any("completed 10/10 -> 7/10" in f for f in lost[0]["flags"])
    assert lost[0]["failure_causes"][1] == {"body pitch beyond 45 deg": 3}
    worse = statistical_comparison(_runs(before, 10), _runs(other_seeds + 0.5, 10))
    assert any(f.startswith("median pitch_rms_deg") for f in worse[0]["flags"])
    report = statistical_report(worse)
    assert "0/1 cases within the seed-to-seed spread" in report and "closed-loop" in report


def test_one_lost_completion_of_a_clean_case_is_flagged_and_a_noisy_case_may_lose_one() -> None:
    rms = np.full(10, 0.6) + np.linspace(-0.05, 0.05, 10)
    clean = statistical_comparison(_runs(rms, 10), _runs(rms, 9))
    assert any("completed 10/10 -> 9/10" in f for f in clean[0]["flags"])
    noisy = statistical_comparison(_runs(rms, 5), _runs(rms, 4))
    assert not any(f.startswith("completed") for f in noisy[0]["flags"])

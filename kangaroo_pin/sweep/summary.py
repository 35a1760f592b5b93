"""What a sweep's records add up to: counts, timing, failures and stale records."""

from __future__ import annotations

from typing import Any

from kangaroo_pin.sweep.keys import describe

__all__ = ["summarize"]


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and timing of a sweep's records: items, ok, failed, cached (skipped), run now, total and mean
    elapsed time [s], the distinct errors with their counts, each failed item (``failures``: its params, as
    ``seed=3, x=1.0``, and its error), and the stale records: ``stale_rerun`` (stored by other code or config and
    run again), ``stale_reused`` (kept as asked) and ``stale_reasons`` (reason -> count)."""
    errors: dict[str, int] = {}
    failures: list[dict[str, str]] = []
    reasons: dict[str, int] = {}
    for r in records:
        if r.get("status") != "ok":
            e = str(r.get("error"))
            errors[e] = errors.get(e, 0) + 1
            failures.append({"params": describe(r.get("params") or {}), "error": e})
        why = r.get("stale") or r.get("replaced_stale")
        if why:
            reasons[why] = reasons.get(why, 0) + 1
    elapsed = [r["elapsed_s"] for r in records if r.get("elapsed_s") is not None and not r.get("cached")]
    return {
        "items": len(records),
        "ok": sum(1 for r in records if r.get("status") == "ok"),
        "failed": sum(1 for r in records if r.get("status") != "ok"),
        "skipped_cached": sum(1 for r in records if r.get("cached")),
        "ran_now": sum(1 for r in records if not r.get("cached")),
        "stale_rerun": sum(1 for r in records if r.get("replaced_stale")),
        "stale_reused": sum(1 for r in records if r.get("stale")),
        "task_time_total_s": float(sum(elapsed)),
        "task_time_mean_s": float(sum(elapsed) / len(elapsed)) if elapsed else None,
        "errors": errors,
        "failures": failures,
        "stale_reasons": reasons,
    }

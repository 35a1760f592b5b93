"""Test-suite settings.

Property tests (Hypothesis) draw fresh examples on every run on a developer's machine, which is how they find new
counterexamples; under CI (the ``CI`` environment variable set, as ``.ci/run`` runs) they are derandomised, so a
submission's verdict does not depend on which examples one run happened to draw.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

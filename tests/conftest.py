"""Shared test set-up.

Hypothesis runs under a fixed-seed profile by default (``ci``: derandomized, no example
database), so ``make test`` draws the same examples on every machine and every run: a red
run is red again.  ``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``) draws fresh random examples,
ten times as many, for deliberate fuzzing; every example it ever finds failing is kept as an
``@example`` beside its test.
"""

import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).parent))

settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile(
    "fuzz", derandomize=False, database=None, deadline=None, print_blob=True, max_examples=1000,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

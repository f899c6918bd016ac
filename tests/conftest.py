"""Test-suite set-up, once for every test file.

* ``tests/`` goes on ``sys.path`` here (the oracles, ``world`` and the other shared modules
  are imported by name); no test file touches ``sys.path`` itself.
* Hypothesis runs from one registered profile. ``gate`` (the default, used by ``make test``
  and CI) is derandomized, has no deadline and no example database: the same examples on every
  machine and every fresh clone, so the gate cannot pass or fail by chance. ``fuzz``
  (``make fuzz``, ``SHIELD_HYPOTHESIS_PROFILE=fuzz``) is the random exploration: fresh random
  examples each run, ten times as many (``oracles.n_examples``), no deadline. What it finds
  becomes a regression file in ``tests/regressions/`` (see ``test_regressions.py``).
"""

from __future__ import annotations

import os
import sys

from hypothesis import settings

TESTS = os.path.dirname(os.path.abspath(__file__))
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)

PROFILE_ENV = "SHIELD_HYPOTHESIS_PROFILE"
settings.register_profile("gate", derandomize=True, deadline=None, database=None, print_blob=True)
settings.register_profile("fuzz", derandomize=False, deadline=None, database=None, print_blob=True)
settings.load_profile(os.environ.get(PROFILE_ENV, "gate"))

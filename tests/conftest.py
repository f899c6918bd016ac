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

try:  # Hypothesis >= 6.13x mixes in numeric literals read from every loaded local module
    from hypothesis.internal.conjecture import providers as _providers
except ImportError:  # pragma: no cover - other Hypothesis versions
    _providers = None

TESTS = os.path.dirname(os.path.abspath(__file__))
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)

PROFILE_ENV = "SHIELD_HYPOTHESIS_PROFILE"
settings.register_profile("gate", derandomize=True, deadline=None, database=None, print_blob=True)
settings.register_profile("fuzz", derandomize=False, deadline=None, database=None, print_blob=True)
PROFILE = os.environ.get(PROFILE_ENV, "gate")
settings.load_profile(PROFILE)

# Which local modules are loaded when a test draws depends on the tests that ran before it in
# the same process (pytest-xdist hands them out dynamically), so Hypothesis's pool of "local
# constants" would make derandomized examples differ from run to run. The gate draws from the
# strategies alone: the same examples on every run and every clone. (The global constant pool,
# 0, 1, inf, the float edges, ... is unaffected and still used.)
if PROFILE == "gate" and _providers is not None and hasattr(_providers, "_get_local_constants"):
    _NO_LOCAL_CONSTANTS = type(_providers._local_constants)()
    _providers._get_local_constants = lambda: _NO_LOCAL_CONSTANTS

"""pytest configuration shared by the test-suite.

Hypothesis runs derandomized (the same examples on every run and machine, so the
suite is deterministic) and without an example database (no .hypothesis/ directory
is written into the work tree). Set HYPOTHESIS_PROFILE=explore for random search.

The on-disk configuration cache (``pwlsim.statespace._diskcache``) is off: a test's
counts of built configurations must not depend on what earlier runs left on the
machine. Its own tests (tests/test_statespace_diskcache.py) turn it on in a
temporary directory.
"""

import os

os.environ["PWLSIM_CACHE_DIR"] = "off"

from hypothesis import settings

settings.register_profile("pwlsim", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "pwlsim"))

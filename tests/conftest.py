"""Suite-wide settings."""

from __future__ import annotations

from hypothesis import settings

# The first call of a compiled kernel includes its compile (or cache load) time, which
# has nothing to do with the property under test: no per-example deadline.
settings.register_profile("gcs", deadline=None, max_examples=100)
settings.load_profile("gcs")

"""Test settings shared by the suite."""

from hypothesis import settings

# numba compiles a kernel on its first call (cached afterwards): no per-example deadline
settings.register_profile("fuzzyseg", deadline=None)
settings.load_profile("fuzzyseg")

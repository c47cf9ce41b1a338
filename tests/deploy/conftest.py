# The deployment tests' fixtures live in deploylib.py (importable by the tests by that name).
from deploylib import bundle, graph, installed  # noqa: F401

"""Deprecated: the old name of :mod:`orchestrator.excitation`, kept for one release (0.2); import
from ``orchestrator.excitation`` instead (docs/architecture.md, "Old import paths")."""
from .excitation import *  # noqa: F401,F403  (one-line re-export of the old name)
from .excitation import __all__  # noqa: F401

"""Moved to :mod:`drake_grasp.viz.meshcat_cli`: this name is the same module, for old
imports."""

import sys

from .viz import meshcat_cli as _meshcat_cli

sys.modules[__name__] = _meshcat_cli

"""Moved to :mod:`drake_grasp.viz.viewer`: this name is the same module, for old imports."""

import sys

from .viz import viewer as _viewer

sys.modules[__name__] = _viewer

"""Renamed :mod:`drake_grasp.ik` (the inverse-kinematics stage): this name is the same
module, for old imports."""

import sys

from . import ik as _ik

sys.modules[__name__] = _ik

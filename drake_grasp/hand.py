"""Compatibility alias of :mod:`drake_grasp.hands` (the hand subpackage); ``python -m
drake_grasp.hand MODEL`` still describes a hand model."""

import sys

from .hands import *  # noqa: F403
from .hands import __all__  # noqa: F401
from .hands.__main__ import main

if __name__ == "__main__":
    sys.exit(main())

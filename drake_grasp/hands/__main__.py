"""``python -m drake_grasp.hands MODEL``: print a hand model's description and its automatic
answer as an override file."""

from __future__ import annotations

import argparse
import sys

from ..errors import HandModelError
from .loader import load_hand


def main(argv: list[str] | None = None) -> int:
    """Print a hand model's description and its automatic answer as an override file."""
    parser = argparse.ArgumentParser(description="Describe a hand model (drake_grasp).")
    parser.add_argument("model", help=".sdf, .urdf or MJCF .xml hand model")
    parser.add_argument("--override", help="override TOML file", default=None)
    parser.add_argument("--no-cache", action="store_true")
    args = parser.parse_args(argv)
    try:
        hand = load_hand(args.model, args.override, use_cache=not args.no_cache)
    except HandModelError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a crash is reported in one line, not as a traceback
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        print(
            f"error: internal error while loading {args.model}: {type(exc).__name__}: "
            f"{first[:300]} (please report it with the model file)",
            file=sys.stderr,
        )
        return 4
    print(hand.summary())
    for a, b in hand.collision_filter_pairs:
        print(f"  filtered: {a} - {b}")
    print()
    print(hand.overrides_toml())
    return 0


if __name__ == "__main__":
    sys.exit(main())

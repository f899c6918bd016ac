"""``make demo``: the project's main job. Until the evaluation lands it runs the scripted tour."""

from __future__ import annotations

import argparse

from examples import scripted_demo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="a shorter run")
    args = parser.parse_args()
    scripted_demo.main(quick=args.quick)


if __name__ == "__main__":
    main()

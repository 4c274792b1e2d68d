"""PUMA560, two contacts on one link (Park & Khatib 2008, §4.1, Figs. 6-8).

What you see: the two-bar tool presses on the table (blue arrow) and on the vertical board (red
arrow) with force steps of 5 N each, one contact at a time; the other force does not move. Then
the wrist swings along x while the tool orientation is held, and both tips slide.

    python examples/puma560_two_contacts.py              # live Meshcat view, then a replay
    python examples/puma560_two_contacts.py --headless --duration 3 --ideal
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``puma560_two_contacts``; see the module docstring."""
    return run_example("puma560_two_contacts", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

"""PUMA560, three sliding contacts over two links (Park & Khatib 2008, §4.2 case 2, Fig. 11).

What you see: the static three-contact experiment while joint 4 follows a sinusoid, so the tips
slide on the table and the board and the link-3 contact slides across the link (its point is
re-estimated every servo tick). The force noise grows while the contacts slide (Fig. 8).

    python examples/puma560_three_contacts_moving.py
    python examples/puma560_three_contacts_moving.py --headless --duration 3
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``puma560_three_contacts_moving``; see the module docstring."""
    return run_example("puma560_three_contacts_moving", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

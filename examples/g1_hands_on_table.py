"""Unitree G1 leaning on a table with both hands, each hand's force stepping in turn.

What you see: G1 stands on both feet and leans on the table in front with both hands; the left
hand's force steps from 10 to 25 N, then the right one's, at the top of the hierarchy, while the
centre of mass shifts 2 cm toward the table.

    python examples/g1_hands_on_table.py                # live Meshcat view, then a replay
    python examples/g1_hands_on_table.py --headless --duration 3 --ideal
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``g1_hands_on_table``; see the module docstring."""
    return run_example("g1_hands_on_table", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

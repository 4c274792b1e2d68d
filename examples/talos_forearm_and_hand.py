"""TALOS, left forearm on a table and right hand on a wall, both force-controlled (§4.2).

What you see: TALOS stands on both feet, rests its left forearm (a link, not an end effector) on
the table (its middle held where it lies) and presses its right hand on the wall; each contact's
force steps in turn while the other holds, and the centre of mass sways sideways below both.

    python examples/talos_forearm_and_hand.py           # live Meshcat view, then a replay
    python examples/talos_forearm_and_hand.py --headless --duration 3 --ideal
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``talos_forearm_and_hand``; see the module docstring."""
    return run_example("talos_forearm_and_hand", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

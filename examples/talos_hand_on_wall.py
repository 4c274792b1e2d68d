"""TALOS, right hand pressing on a wall while it stands on both feet.

What you see: TALOS stands on its two feet (rigid supports, their wrenches drawn at the soles'
centres of pressure) and presses its right hand on the wall in front; the hand's normal force
steps between 20 and 60 N at the top of the hierarchy while the centre of mass, leaning 4 cm
toward the wall, sways ±3 cm sideways below it, with the torso orientation and the posture lower
still.

    python examples/talos_hand_on_wall.py               # live Meshcat view, then a replay
    python examples/talos_hand_on_wall.py --headless --duration 3 --ideal
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``talos_hand_on_wall``; see the module docstring."""
    return run_example("talos_hand_on_wall", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

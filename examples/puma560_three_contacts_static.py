"""PUMA560, three contacts over two links, static (Park & Khatib 2008, §4.2 case 1, Fig. 10).

What you see: link 3 leans on a surface beside it while the tool tips press on the table and the
board; square waves between -5 N and -15 N run on one contact at a time, the two others hold
-5 N. The motion holds the link-3 contact position along the link and joints 4 and 6.

    python examples/puma560_three_contacts_static.py
    python examples/puma560_three_contacts_static.py --headless --duration 3 --controller analytic
"""

from __future__ import annotations

import sys

from wbc.outputs import run_example


def main(argv: list[str] | None = None) -> int:
    """Run the scenario ``puma560_three_contacts_static``; see the module docstring."""
    return run_example("puma560_three_contacts_static", argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

"""Python's cyclic garbage collector kept out of the way of a command's start-up.

A collection of the oldest generation walks every container object alive: after the numerical
stack, the schema and the scenario are loaded that is some 10⁵ objects, all of them kept to the
end of the process, and a ``wbc run`` spent about a tenth of its time in such walks
(docs/performance.md §2.13). :class:`StartUp` pauses the collector while a command imports and
builds, then freezes what was built (``gc.freeze``: later collections skip it) and resumes.
Reference counting frees everything as before; only the cycles made during start-up wait.
"""

from __future__ import annotations

import gc
from types import TracebackType


class StartUp:
    """The collector paused from ``__enter__`` until :meth:`done` (or the block's end).

    :meth:`done` freezes every object alive (they stay for the process's life: modules, models,
    the scenario) and resumes collection. With ``thaw`` leaving the block unfreezes them again,
    so a caller that runs several commands in one process (the tests) keeps a normal collector;
    without it they stay frozen, and the interpreter's exit does not walk them either.

    Args:
        thaw: unfreeze at the end of the block.

    """

    def __init__(self, *, thaw: bool = True) -> None:
        self._was_enabled = gc.isenabled()
        self._active = False
        self._thaw = thaw

    def __enter__(self) -> StartUp:
        self._was_enabled = gc.isenabled()
        self._active = True
        gc.disable()
        return self

    def done(self) -> None:
        """Start-up is over: freeze what it built, collect again (as before the block)."""
        if not self._active:
            return
        self._active = False
        gc.freeze()
        if self._was_enabled:
            gc.enable()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.done()
        if self._thaw:
            gc.unfreeze()

"""One progress bar per command on a terminal (tqdm), silent otherwise.

A :class:`Progress` opened while another one is open does not draw a second bar: it shows as
the outer bar's sub-description (``label k/total``), so nested work (a report running
allocations, a verification running simulations) shows a single bar.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm

#: The open Progress objects, outermost first.
_open: list[Progress] = []

#: Seconds between redraws (tqdm's own mininterval, and the sub-description's).
REDRAW_INTERVAL = 0.1


class Progress:
    """Progress over ``total`` steps; ``update(k)`` advances; use it as a context manager.

    Args:
        total: number of steps (at least 1 is shown).
        label: what is being done.
        enabled: draw a bar; default: when ``file`` is a terminal.
        file: the stream of the bar, default stderr.
    """

    def __init__(
        self,
        total: int,
        label: str = "",
        *,
        enabled: bool | None = None,
        file: TextIO | None = None,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.done = 0
        stream = sys.stderr if file is None else file
        isatty = getattr(stream, "isatty", None)
        self.enabled = bool(isatty and isatty()) if enabled is None else bool(enabled)
        self._outer = _open[0] if _open else None
        self._bar: tqdm | None = None
        if self._outer is None and self.enabled:
            self._bar = tqdm(
                total=self.total,
                desc=label,
                file=stream,
                leave=False,
                dynamic_ncols=True,
                mininterval=REDRAW_INTERVAL,
                unit="step",
            )
        _open.append(self)
        self._closed = False
        self._shown = 0.0
        self._show_in_outer(force=True)

    def _show_in_outer(self, *, force: bool) -> None:
        outer = self._outer
        if outer is None or outer._bar is None:
            return
        now = time.monotonic()
        if force or now - self._shown >= REDRAW_INTERVAL or self.done == self.total:
            self._shown = now
            outer._bar.set_postfix_str(f"{self.label} {self.done}/{self.total}", refresh=True)

    def update(self, k: int = 1) -> None:
        """Advance by ``k`` steps (never past ``total``)."""
        k = min(int(k), self.total - self.done)
        if k <= 0:
            return
        self.done += k
        if self._bar is not None:
            self._bar.update(k)
        self._show_in_outer(force=False)

    def close(self) -> None:
        """Remove the bar (or this sub-description from the outer bar)."""
        if self._closed:
            return
        self._closed = True
        if self in _open:
            _open.remove(self)
        if self._bar is not None:
            self._bar.close()
        elif self._outer is not None and self._outer._bar is not None:
            self._outer._bar.set_postfix_str("", refresh=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

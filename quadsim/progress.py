"""Progress of a long job on stderr: a tqdm bar on a terminal, a plain line per 10% otherwise.

A log file or a CI console gets no carriage-return updates (which pile up into one unreadable
line there), only ``name: 10% (t = 1.00 of 10.00 s, 0.9 s elapsed)`` lines.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from tqdm import tqdm


class Progress:
    """Progress towards ``total`` (simulated seconds, variants, ...), fed the amount done."""

    def __init__(
        self,
        total: float,
        *,
        unit: str,
        desc: str,
        enabled: bool = True,
        delay: float = 2.0,
        stream: TextIO | None = None,
    ) -> None:
        """Start counting.

        Args:
          total: Amount of the whole job (> 0) [unit].
          unit: What is counted, for the display ("s" of simulated time, "variants").
          desc: Name of the job, in front of the bar or line.
          enabled: False: show nothing.
          delay: Seconds of wall time before anything is shown (a short job shows nothing) [s].
          stream: Where to write (default: stderr).
        """
        self.total, self.unit, self.desc = float(total), unit, desc
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > 0
        self.delay = delay
        self.start = time.perf_counter()
        self.done = 0.0
        self.bar: tqdm | None = None
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next_tenth = 1
        if self.enabled and self.tty:
            self.bar = tqdm(
                total=self.total,
                unit=unit,
                desc=desc,
                file=self.stream,
                delay=delay,
                dynamic_ncols=True,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} {unit} "
                "[{elapsed}<{remaining}]",
            )

    def update(self, done: float) -> None:
        """Report the amount done so far (monotone; clamped to the total)."""
        if not self.enabled:
            return
        done = min(max(done, self.done), self.total)
        if self.bar is not None:
            self.bar.update(done - self.done)
        else:
            elapsed = time.perf_counter() - self.start
            while self._next_tenth <= 10 and done >= self.total * self._next_tenth / 10 - 1e-12:
                # Before the delay the tenths pass unprinted: a short job prints nothing, as
                # the terminal's bar (tqdm's delay) shows nothing.
                if elapsed >= self.delay:
                    print(
                        f"{self.desc}: {10 * self._next_tenth:3d}% ({done:g} of "
                        f"{self.total:g} {self.unit}, {elapsed:.1f} s elapsed)",
                        file=self.stream,
                        flush=True,
                    )
                self._next_tenth += 1
        self.done = done

    def close(self) -> None:
        """End the bar's line."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None

"""Progress of the report: stages named as they start, and a count of the work inside long ones.

:func:`throttlectl.reporting.report.build_report` calls a progress object's

* ``stage(name)`` as each stage starts (:func:`~throttlectl.reporting.report.stage_names`), and
* ``count(done, total, unit)`` inside the stages whose work is a known number of runs: the gear x
  speed sweep (``cases``) and the robustness study (``runs``: varied plants x strategies). The
  first call of a stage has ``done = 0``.

(A plain callable is taken as ``stage`` alone.) Two implementations, for the CLI:

* :class:`TerminalProgress`: one tqdm bar over the stages with the count of the current stage
  beside it (``report: 5/9 stages [00:12, robustness 40/80 runs]``); no time estimate, since the
  stages differ by 100x in length and an ETA from their count would be false;
* :class:`LogProgress`: without a terminal, lines on a stream (stderr): one as each stage
  starts, with the previous stage's time, and inside a counted stage at most
  :data:`LogProgress.LINES_PER_STAGE` more, at each quarter of the work (not one per case), so
  that a log shows where the time goes and stays short.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class LogProgress:
    """Progress as lines on ``stream``: ``report: [3/9] loop margins (previous stage 4.2 s)``
    and, inside a counted stage, ``report: [6/9] gear x speed maps: 30/60 cases (3.1 s)``."""

    LINES_PER_STAGE = 4
    """Count lines per stage at most (at 25, 50, 75 and 100 % of the work)."""

    def __init__(self, n_stages: int, stream: TextIO | None = None, prefix: str = "report"):
        self.n_stages = n_stages
        self.stream = stream if stream is not None else sys.stderr
        self.prefix = prefix
        self.index = 0
        self.name = ""
        self._t0 = time.perf_counter()
        self._quarter = 0

    def _line(self, text: str) -> None:
        print(f"{self.prefix}: [{self.index}/{self.n_stages}] {text}", file=self.stream,
              flush=True)

    def stage(self, name: str) -> None:
        now = time.perf_counter()
        previous = f" (previous stage {now - self._t0:.1f} s)" if self.index else ""
        self.index += 1
        self.name, self._t0, self._quarter = name, now, 0
        self._line(f"{name}{previous}")

    def count(self, done: int, total: int, unit: str) -> None:
        if total <= 0:
            return
        # the quarters passed: 1..4; a line only when a new one is reached
        quarter = min(self.LINES_PER_STAGE, done * self.LINES_PER_STAGE // total)
        if quarter <= self._quarter:
            return
        self._quarter = quarter
        self._line(f"{self.name}: {done}/{total} {unit} "
                   f"({time.perf_counter() - self._t0:.1f} s)")


class TerminalProgress:
    """A tqdm bar over the stages on ``stream``, the current stage's count as its postfix.

    A context manager (closes the bar). ``disable=None``: silent when ``stream`` is not a
    terminal (tqdm's rule); ``False`` forces it on (tests)."""

    def __init__(self, n_stages: int, stream: TextIO | None = None, disable: bool | None = None,
                 description: str = "report"):
        from tqdm import tqdm

        self.bar = tqdm(total=n_stages, desc=description, unit="stage", disable=disable,
                        leave=False, file=stream if stream is not None else sys.stderr,
                        bar_format="{desc}: {n_fmt}/{total_fmt} stages [{elapsed}{postfix}]",
                        mininterval=0.2)
        self.name = ""
        self._started = False

    def stage(self, name: str) -> None:
        self.name = name
        self.bar.set_postfix_str(name, refresh=False)
        if self._started:
            self.bar.n += 1  # the previous stage is done; drawn with the new name at once
        self._started = True
        self.bar.refresh()

    def count(self, done: int, total: int, unit: str) -> None:
        self.bar.set_postfix_str(f"{self.name} {done}/{total} {unit}")

    def close(self) -> None:
        self.bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

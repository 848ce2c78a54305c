"""The study's progress bar: cases done, failed, timed out, lost, rate and time left
(tqdm, on stderr)."""

import sys
import time

from tqdm import tqdm


class StudyProgress:
    """A tqdm bar over the cases to run, with the failed, timed-out and lost counts and the
    time left beside it.

    The time left is measured from the first finished case on (the FMU build and the
    cluster's start before it are not the cases' pace): (cases to go) x (time since the
    first finished case) / (cases finished since).

    Parameters
    ----------
    total : int
        Cases to run in this invocation.
    skipped : int
        Cases already on disk (resumed), shown in the description.
    enabled : bool
        False: no bar (messages still go to ``stream``).
    """

    def __init__(self, name, total, skipped=0, enabled=True, stream=None, clock=time.monotonic):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.total = total
        self.failed = 0
        self.timed_out = 0
        self.lost = 0
        self.done = 0
        self.clock = clock
        self.first_finished = None
        label = f"{name} ({skipped} resumed)" if skipped else name
        self.bar = tqdm(total=total, desc=label, unit="case", file=self.stream, disable=not enabled,
                        dynamic_ncols=True, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self._show()

    def message(self, text):
        """A line above the bar (or on the stream without one)."""
        if self.enabled:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream)

    def start(self):
        """The cases are being sent out (the bar's elapsed time is reset)."""
        if self.enabled:
            self.bar.reset(total=self.total)
            self._show()

    def time_left(self):
        """s left, or None before two cases have finished."""
        if self.first_finished is None or self.done < 2:
            return None
        rate = (self.done - 1) / max(self.clock() - self.first_finished, 1e-9)
        return (self.total - self.done - self.lost) / rate

    def case_finished(self, verdict):
        self.done += 1
        if self.first_finished is None:
            self.first_finished = self.clock()
        if verdict == "failed":
            self.failed += 1
        elif verdict == "timed out":
            self.timed_out += 1
        if self.enabled:
            self.bar.update(1)
        self._show()

    def case_lost(self):
        """A case lost every time it was sent out (not written)."""
        self.lost += 1
        self._show()

    def _show(self):
        if not self.enabled:
            return
        left = self.time_left()
        text = f"failed {self.failed}"
        if self.timed_out:
            text += f", timed out {self.timed_out}"
        if self.lost:
            text += f", lost {self.lost}"
        text += ", left " + ("?" if left is None else f"{int(left) // 60:02d}:{int(left) % 60:02d}")
        self.bar.set_postfix_str(text, refresh=True)

    def close(self):
        self.bar.close()

"""The study's progress bar: cases done, failed, rate and time left (tqdm, on stderr)."""

import sys

from tqdm import tqdm


class StudyProgress:
    """A tqdm bar over the cases to run, with the failed count beside it.

    Parameters
    ----------
    total : int
        Cases to run in this invocation.
    skipped : int
        Cases already on disk (resumed), shown in the description.
    enabled : bool
        False: no bar (messages still go to ``stream``).
    """

    def __init__(self, name, total, skipped=0, enabled=True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.failed = 0
        self.done = 0
        label = f"{name} ({skipped} resumed)" if skipped else name
        self.bar = tqdm(total=total, desc=label, unit="case", file=self.stream, disable=not enabled,
                        dynamic_ncols=True, smoothing=0.1)
        if enabled:
            self.bar.set_postfix_str("failed 0", refresh=False)

    def message(self, text):
        """A line above the bar (or on the stream without one)."""
        if self.enabled:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream)

    def case_finished(self, verdict):
        self.done += 1
        if verdict == "failed":
            self.failed += 1
        if self.enabled:
            self.bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self.bar.update(1)

    def close(self):
        self.bar.close()

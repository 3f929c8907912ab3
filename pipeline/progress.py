"""Progress bars for long stages: on a terminal only, silent in logs, CI and tests.

A bar goes to stderr (the log lines go to stdout) and is drawn only when stderr is a terminal,
so a stage run by `dvc repro` into a file, by CI or by a test prints nothing extra.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int, label: str | None, unit: str = "job") -> tqdm:
    """A bar of ``total`` ``unit``s named ``label``; disabled (every call a no-op) when ``label``
    is None or stderr is not a terminal."""
    return tqdm(total=total, desc=label, unit=unit, leave=False, file=sys.stderr, dynamic_ncols=True,
                disable=label is None or not sys.stderr.isatty())

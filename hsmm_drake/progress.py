"""Progress bars (tqdm, on stderr) for learning and sweeps, and console lines that do not break them."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int, desc: str, unit: str = "it", enabled: bool = True) -> tqdm:
    """A tqdm bar on stderr (a no-op when not ``enabled``); use it as a context manager."""
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, file=sys.stderr,
                dynamic_ncols=True, leave=False)


def say(line: str) -> None:
    """Prints a line to stdout without breaking an active progress bar."""
    tqdm.write(line, file=sys.stdout)

"""Screenshots taken once the picture has stopped changing.

A Rerun viewer draws a freshly opened recording over several frames after it has loaded
(plots settle, queries land, start-up notifications fade), so a screenshot taken when
loading ends shows empty or half-drawn panels. No API reports "drawn"; the picture itself
does: :func:`steady_screenshot` captures until consecutive captures are identical.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def steady_screenshot(capture: Callable[[], bytes], *, timeout: float = 60.0,
                      interval: float = 0.5, repeats: int = 2) -> tuple[bytes, bool]:
    """Capture until ``repeats`` consecutive captures are byte-identical.

    Args:
        capture: returns the current picture (PNG bytes); deterministic rendering makes
            an unchanged picture byte-identical.
        timeout: seconds to wait at most.
        interval: seconds between captures.
        repeats: identical captures in a row that count as steady (>= 2).
    Returns:
        (the last capture, whether it was steady before the timeout).
    """
    if repeats < 2:
        raise ValueError(f"repeats: must be >= 2, got {repeats}")
    end = time.monotonic() + timeout
    last, same = capture(), 1
    while same < repeats:
        if time.monotonic() > end:
            return last, False
        time.sleep(interval)
        now = capture()
        same = same + 1 if now == last else 1
        last = now
    return last, True

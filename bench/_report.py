"""What the benchmarks' reports share: the target line of a row, the versions that produced it,
and the printing and writing of the report."""

from __future__ import annotations

import platform
import statistics
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path


def target_line(label: str, rates: Sequence[float], base: Sequence[float], target: float, digits: int) -> str:
    """``Target Tx, label: Rx (met | NOT met); per-repeat paired ratios lo-hi``: the ratio of the
    medians of ``rates`` and ``base`` against ``target``, and the spread of the repeat-by-repeat ratios."""
    ratio = statistics.median(rates) / statistics.median(base)
    paired = [a / b for a, b in zip(rates, base, strict=True)]
    status = "met" if ratio >= target else "NOT met"
    return (
        f"Target {target:g}x, {label}: {ratio:.{digits}f}x ({status}); "
        f"per-repeat paired ratios {min(paired):.{digits}f}x-{max(paired):.{digits}f}x."
    )


def versions(names: Sequence[str]) -> str:
    """The Python, the machine, and ``name version`` of each distribution (``(not installed)``)."""
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            found.append(f"{name} (not installed)")
    where = f"Python {platform.python_version()} on {platform.machine()}, {platform.system()}"
    return f"{where}; {', '.join(found)}"


def publish(text: str, out: str | Path) -> None:
    """Print the report and write it to ``out`` (its folder created)."""
    print(text)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"written to {out}", file=sys.stderr)

"""The line that heads every results file: versions, the processor, the core count and the date.

Timings depend on the machine, so each script prints this first (``# ...``); compare only numbers
measured side by side on one machine.
"""

from __future__ import annotations

import datetime
import os
import platform

import numba
import numpy as np


def cpu() -> str:
    """The processor's model name from /proc/cpuinfo (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def header() -> str:
    """``# ldpend V, numba V, numpy V, <CPU>, N cores, YYYY-MM-DD``."""
    import ldpend

    return (f"# ldpend {ldpend.__version__}, numba {numba.__version__}, numpy {np.__version__}, {cpu()}, "
            f"{os.cpu_count()} cores, {datetime.date.today().isoformat()}")

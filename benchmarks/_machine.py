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
    """The processor from /proc/cpuinfo (Linux): model name, family, model and clock (a virtual
    machine's model name may be only the vendor's line, "AMD EPYC"); else what ``platform`` knows."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if not line.strip():
                    break  # the first processor is enough
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    if "model name" not in fields:
        return platform.processor() or platform.machine()
    extra = [f"family {fields['cpu family']}" if "cpu family" in fields else "",
             f"model {fields['model']}" if "model" in fields else "",
             f"{float(fields['cpu MHz']) / 1000:.2f} GHz" if "cpu MHz" in fields else ""]
    return f"{fields['model name']} ({', '.join(e for e in extra if e)})"


def header() -> str:
    """``# ldpend V, numba V, numpy V, <CPU>, N cores, YYYY-MM-DD``."""
    import ldpend

    return (f"# ldpend {ldpend.__version__}, numba {numba.__version__}, numpy {np.__version__}, {cpu()}, "
            f"{os.cpu_count()} cores, {datetime.date.today().isoformat()}")

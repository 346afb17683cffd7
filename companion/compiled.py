"""What the project's compiled (numba) kernels hold: which argument signatures are loaded.

Numba compiles a kernel, or loads it from its cache, on the first call with a new signature.
In a fresh checkout (or with an empty ``NUMBA_CACHE_DIR``) that costs seconds; in a real-time
loop it stalls the link. The programs therefore warm up (run every path they will fly) before
they talk, and compare :func:`kernel_signatures` before and after the flight: anything new was
compiled in flight, a gap in the warm-up that :func:`report_compiled_in_flight` names in the
log.
"""

from __future__ import annotations

import logging
import sys

log = logging.getLogger(__name__)

PACKAGES = ("companion", "sitl_plant", "mission")


def kernel_signatures() -> frozenset[tuple[str, str]]:
    """(module.function, signature) for every signature the project's loaded kernels hold."""
    from numba.core.registry import CPUDispatcher

    found = set()
    for name, module in list(sys.modules.items()):
        if module is None or name.split(".")[0] not in PACKAGES:
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher) and value.__module__ == name:
                found.update((f"{name}.{attr}", str(sig)) for sig in value.signatures)
    return frozenset(found)


def report_compiled_in_flight(before: frozenset[tuple[str, str]], program: str) -> list[str]:
    """Log (warning) the kernels that gained a signature since ``before``; returns them."""
    new = sorted(f"{fn}{sig}" for fn, sig in kernel_signatures() - before)
    if new:
        log.warning("%s: compiled in flight, after the warm-up (a cold cache stalls the link "
                    "there): %s", program, "; ".join(new))
    return new

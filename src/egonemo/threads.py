"""How many threads torch runs each operation on: one per free core, at least one.

torch splits an operation over its intra-op threads (OpenMP) and waits at its end for the
slowest; a thread that has to share its core with another process holds all of them up, after
every one of the model's few hundred small operations. So on a busy CPU two threads are far
slower than one, and erratically so, while on a quiet one they gain little. On the 2-core AMD
EPYC VM (``benchmarks/bench_threads.py``, four runs, 2026-12-22; a synthetic 36k-point scan +
100 queries, median ms; busy: a process spinning on each core; ``benchmarks/RESULTS.md``,
"Threads on a busy CPU"):

| model | quiet, 1 thread | quiet, 2 threads | busy, 1 thread | busy, 2 threads |
|---|---|---|---|---|
| egonemo-synth-edge | 3.7–6.0 | 3.5–5.9 | 5.0–9.9 | 9.6–304 |
| egonemo-synth | 8.9–13.0 | 8.0–11.8 | 9.4–25 | 25–458 |

One thread per *free* core keeps the quiet gain where there is one and avoids the busy loss:

    threads = max(1, min(cores, ⌊cores − load + ½⌋))

with ``cores`` the cores this process may run on (``os.sched_getaffinity``) and ``load`` the
1-minute load average (``os.getloadavg``; 0 where the platform has none): 2 threads on a quiet
2-core machine, 1 once the load passes 0.5. With it, the edge model took 0.9–1.7× its quiet
time (5.3–5.7 ms) with a process spinning on each core, the default model 1.2–3.0×. The rule
is read when it is applied: the load average counts every runnable process, egonemo's own
earlier runs too, and lags a change of load by about a minute; a CPU quota (cgroups) is not
read. Where the load changes while egonemo runs, or the guess is wrong, give a count: a busy
second thread costs far more than an idle one saves.

Every ``egonemo`` command takes ``--threads N`` (default: ``$OMP_NUM_THREADS`` where it is set,
else the rule) and applies it before it runs. In training it is the training process's
intra-op count; each DataLoader worker (``run.workers``, 0 by default: data is read in the
training process) runs one thread, as torch sets it in every worker, so ``--workers W`` adds
W threads beside the N. From Python, before the first estimate:

    from egonemo.threads import configure_threads
    configure_threads(None)      # the rule; or configure_threads(1), or torch.set_num_threads(1)

:class:`~egonemo.model.estimator.MoDEstimator` leaves the count as it finds it. numba's thread
count is not set: none of egonemo's compiled loops runs in parallel (the pillar pass, the
canonical turn and the ray caster are one thread each), and ``numba.set_num_threads(1)``
against ``(2)`` made no difference beyond the noise in the runs above.
"""

from __future__ import annotations

import math
import os
import sys

THREADS_ENV = "OMP_NUM_THREADS"
"""The environment variable torch (OpenMP) starts from, and that the CLI's default honours."""


def thread_rule(cores: int, load: float) -> int:
    """Intra-op threads for ``cores`` usable cores under a load average of ``load``: the free
    cores, rounded to the nearest whole core, at least 1 and at most ``cores``."""
    if cores < 1:
        raise ValueError(f"cores must be at least 1, got {cores}")
    return max(1, min(cores, math.floor(cores - max(load, 0.0) + 0.5)))


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the platform has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def load_average() -> float:
    """The 1-minute load average; 0 where the platform has none (Windows)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return 0.0


def configure_threads(threads: int | None = None) -> int:
    """Set torch's intra-op threads to ``threads`` (None: :func:`thread_rule` of this machine
    now) and return the count.

    torch is not imported for it: before torch is imported this sets ``$OMP_NUM_THREADS``,
    which torch reads when it starts, and which the processes this one starts inherit
    (Lightning's DDP ranks keep it rather than pick cores ÷ processes); after, it calls
    ``torch.set_num_threads``.
    """
    count = thread_rule(usable_cores(), load_average()) if threads is None else threads
    if count < 1:
        raise ValueError(f"threads must be at least 1, got {count}")
    if "torch" in sys.modules:
        import torch

        torch.set_num_threads(count)
    else:
        os.environ[THREADS_ENV] = str(count)
    return count


def threads_from_environment() -> int | None:
    """``$OMP_NUM_THREADS`` as a count, None where it is unset, empty or not a positive whole
    number (OpenMP then ignores it too)."""
    value = os.environ.get(THREADS_ENV, "").strip()
    return int(value) if value.isdigit() and int(value) > 0 else None

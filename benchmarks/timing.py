"""Timing and verdicts shared by the benchmark modules.

Every timed row keeps each repeat's time and reports the median and the
min-max. Callables that are compared run interleaved (A B A B ...), and a
ratio against a baseline is taken round by round (A / B within one round), so
that a slow spell on this shared machine hits both sides of a ratio.

A target gets one of three verdicts:
- "met": the worst repeat meets it (the slowest run for a rate, the worst
  round's ratio for "at most k x" / "at least k x", the fits to the min-times
  and to the max-times for a scaling exponent);
- "marginal": only the median meets it;
- "not met": the median misses it.
A target on a count or a value (solves, objective, memory) has no repeats:
"met" or "not met".
"""

from __future__ import annotations

import itertools
import statistics
import time

MET, MARGINAL, NOT_MET = "met", "marginal", "not met"
_groups = itertools.count()


def spread(times) -> dict:
    """{median_s, min_s, max_s, repeats, times_s} of a list of times (s)."""
    times = [float(t) for t in times]
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times), "repeats": len(times),
            "times_s": times}


def interleaved(fns: dict, repeats: int, inner: int = 1) -> dict:
    """Call each callable once (its first call, which compiles: timed apart as
    'first_s' and never counted as a repeat), then `repeats` rounds A B A B ...
    A repeat is `inner` calls back to back, timed together and divided by
    `inner` (for runs of ~1 ms, so that one scheduler hiccup does not decide
    a repeat). Returns per name: spread() of the repeats, 'first_s', 'value'
    (the first call's result) and 'group' (an id shared by the callables of
    one call, whose i-th repeats ran in the same round)."""
    group = next(_groups)
    first, times, values = {}, {k: [] for k in fns}, {}
    for k, f in fns.items():
        t = time.perf_counter()
        values[k] = f()
        first[k] = time.perf_counter() - t
    for _ in range(repeats):
        for k, f in fns.items():
            t = time.perf_counter()
            for _ in range(inner):
                f()
            times[k].append((time.perf_counter() - t) / inner)
    return {k: {**spread(times[k]), "first_s": first[k], "value": values[k], "group": group} for k in fns}


def round_ratios(a, b) -> dict:
    """Per-round ratios a_i / b_i of two timings from one interleaved call
    (dicts with 'times_s', or lists): {median, min, max, rounds}."""
    ta = a["times_s"] if isinstance(a, dict) else a
    tb = b["times_s"] if isinstance(b, dict) else b
    if len(ta) != len(tb) or not ta:
        raise ValueError("round ratios need the same number of rounds on both sides")
    r = [x / y for x, y in zip(ta, tb)]
    return {"median": statistics.median(r), "min": min(r), "max": max(r), "rounds": r}


def verdict(worst_ok: bool, median_ok: bool | None = None) -> str:
    """Met when the worst repeat meets the target, marginal when only the
    median does, else not met (median_ok=None: a target without repeats)."""
    if worst_ok:
        return MET
    return MARGINAL if (median_ok if median_ok is not None else False) else NOT_MET


def at_most(ratio: dict, k: float) -> str:
    """Verdict of "A <= k x B" from round_ratios(A, B): the worst round is the largest ratio."""
    return verdict(ratio["max"] <= k, ratio["median"] <= k)


def at_least(ratio: dict, k: float) -> str:
    """Verdict of "A >= k x B" (a speed-up) from round_ratios: the worst round is the smallest ratio."""
    return verdict(ratio["min"] >= k, ratio["median"] >= k)


def fmt_ratio(ratio: dict) -> str:
    return f"{ratio['median']:.2f}x median ({ratio['min']:.2f}-{ratio['max']:.2f} over {len(ratio['rounds'])} rounds)"


def fmt_time(t: dict) -> str:
    """'median (min-max)' in ms, or one value for a single run."""
    if t.get("repeats", 1) <= 1:
        return f"{t['median_s'] * 1e3:.1f} ms (1 run)"
    return f"{t['median_s'] * 1e3:.1f} ms ({t['min_s'] * 1e3:.1f}-{t['max_s'] * 1e3:.1f})"


def interleaved_processes(workers: dict, repeats: int, *, cwd: str, pythonpath: str, inner: int = 1,
                          warmup: int = 1) -> dict:
    """As `interleaved`, with each callable in a process of its own, so that
    each can start JAX with its own device count and CPU set (both are fixed
    when a process starts). `workers`: {name: {"build": "module:function",
    "args": [...], "xla_flags": str or None, "cpus": [core, ...] or None}};
    the function returns a zero-argument callable. Every worker builds and
    calls it once (the compile, 'first_s'), then waits; `warmup` untimed
    rounds follow (a process's first calls after its compile ran up to 25 %
    slower: its allocator and page tables still growing), then the rounds
    A B A B ..., one worker running at a time, each reporting the mean of
    `inner` calls back to back. Returns per name: spread() of the repeats,
    'first_s', 'group'."""
    import json
    import os
    import subprocess
    import sys

    script = (
        "import json, os, sys, time\n"
        "w = json.loads(sys.argv[1])\n"
        "if w.get('cpus'): os.sched_setaffinity(0, set(w['cpus']))  # before JAX starts its threads\n"
        "import importlib\n"
        "mod, _, fn = w['build'].partition(':')\n"
        "call = getattr(importlib.import_module(mod), fn)(*w.get('args', []))\n"
        "t = time.perf_counter(); call(); print(json.dumps(time.perf_counter() - t), flush=True)\n"
        "for line in sys.stdin:\n"
        "    if not line.startswith('run'): break\n"
        "    n = int(line.split()[1])\n"
        "    t = time.perf_counter()\n"
        "    for _ in range(n): call()\n"
        "    print(json.dumps((time.perf_counter() - t) / n), flush=True)\n"
    )
    group = next(_groups)
    procs = {}
    try:
        for name, w in workers.items():
            env = dict(os.environ, PYTHONPATH=pythonpath)
            env.pop("XLA_FLAGS", None)
            if w.get("xla_flags"):
                env["XLA_FLAGS"] = w["xla_flags"]
            procs[name] = subprocess.Popen([sys.executable, "-c", script, json.dumps(w)], cwd=cwd, env=env,
                                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        first = {}
        for name, p in procs.items():  # one at a time: each compile has the machine to itself
            line = p.stdout.readline()
            if not line:
                raise RuntimeError(f"benchmark worker {name!r} exited (code {p.wait()})")
            first[name] = float(json.loads(line))
        times = {k: [] for k in procs}
        for r in range(warmup + repeats):
            for name, p in procs.items():
                p.stdin.write(f"run {inner}\n")
                p.stdin.flush()
                t = float(json.loads(p.stdout.readline()))
                if r >= warmup:
                    times[name].append(t)
    finally:
        for p in procs.values():
            if p.stdin and not p.stdin.closed:
                p.stdin.close()
            p.wait(timeout=60)
    return {k: {**spread(times[k]), "first_s": first[k], "group": group} for k in procs}

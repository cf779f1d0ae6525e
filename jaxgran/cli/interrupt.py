"""Ctrl-C on the command line: SIGINT ends a command at once and the same way
whatever it is doing (importing, compiling, running inside XLA, inside a host
callback that JAX runs, writing a file): one line on stderr, exit status 130.

Why not Python's KeyboardInterrupt: Python runs its signal handler in the main
thread between bytecodes, so not while XLA compiles or runs a program; raised
inside a host callback (fit and optimise record their iterations by
`jax.debug.callback`) JAX catches it and the run goes on, or the runtime is torn
down mid-call (a segmentation fault). Three identical Ctrl-C's ended three ways.

Here the signal is blocked in the main thread and every thread started after
(the mask is set before JAX starts its threads, which inherit it) and taken by
a watcher thread waiting in `signal.sigwait`; where it lands in a thread
started before (numpy's BLAS pool), CPython's C-level handler writes it to a
wakeup pipe that a second watcher reads (`install`). Neither needs anything of
the main thread. On a signal the watcher takes
`jaxgran.io.files.RENAME_LOCK` (a rename in progress finishes first), removes
this process's unfinished temporaries, prints the line and calls `os._exit(130)`,
which runs no interpreter teardown under XLA's busy threads. So a file the
command finished writing stays, a file it was writing is not there, and nothing
else is touched: a sweep's finished chunks stay in its checkpoint, and the line
says how to resume from them (`noting`).

Only the program installs this (`jaxgran.cli.app.main` run as `jaxgran ...`); a
`main([...])` called from Python, as in the tests and notebooks, keeps the
caller's handling of SIGINT.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable

#: Exit status of an interrupted command: 128 + SIGINT, as a shell reports it.
EXIT_INTERRUPTED = 128 + signal.SIGINT

_notes: list[Callable[[], str]] = []
_ending = threading.Lock()


@contextlib.contextmanager
def noting(describe: Callable[[], str]):
    """Within the block, add `describe()` to the line an interrupt prints
    (called then, so it says what is on disk at that moment: a sweep's
    finished chunks). A note that fails is left out."""
    _notes.append(describe)
    try:
        yield
    finally:
        _notes.remove(describe)


def line() -> str:
    """The one line an interrupted command prints: "jaxgran: interrupted" and its notes."""
    parts = []
    for describe in _notes:
        with contextlib.suppress(Exception):
            text = describe()
            if text:
                parts.append(text)
    return "; ".join(["jaxgran: interrupted", *parts])


def end() -> None:
    """End the process as an interrupt does: after any rename in progress,
    one line on stderr, this process's unfinished temporaries removed, status
    130. Safe from any thread and from a signal handler.

    The order keeps the other threads out of the way: this thread holds the
    GIL as long as Python lets it (a long switch interval), the line is
    written before the temporaries go and the other threads' output goes to
    /dev/null after it, and the temporaries are removed last, just before
    `os._exit`, so that a thread still writing into one has no time to report
    the missing file and exit with its own status."""
    if not _ending.acquire(blocking=False):
        return  # another thread is already ending the process
    sys.setswitchinterval(1e3)  # the GIL stays here but for blocking calls
    from ..io import files

    files.RENAME_LOCK.acquire()  # never released: nothing is made or renamed after this
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    text = ("\n" + line() + "\n").encode(errors="replace")  # on its own line, after a bar that was mid-line
    with contextlib.suppress(OSError):
        # the line is the last thing written: from here the other threads (a log handler, a progress
        # bar) write to /dev/null, so that nothing lands after it before the process ends
        err = os.dup(2)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
        os.write(err, text)
    for tmp in files.pending_temporaries():
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    os._exit(EXIT_INTERRUPTED)


def _watch(signals) -> None:
    while True:
        if signal.sigwait(signals) == signal.SIGINT:
            end()


def _watch_wakeup(fd: int) -> None:
    while True:
        try:
            data = os.read(fd, 512)
        except OSError:
            return
        if signal.SIGINT in data:
            end()


def _handler(signum, frame) -> None:
    # in the main thread, between two bytecodes, perhaps inside a rename that holds RENAME_LOCK:
    # end from another thread, which waits for the rename while this one finishes it
    threading.Thread(target=end, name="jaxgran-sigint-end", daemon=True).start()


def install() -> None:
    """Take SIGINT for this process, so that it ends the process at once from
    a thread of its own (`end`), whatever the main thread is doing. Call
    before JAX is imported.

    Two ways in, for the two places a process-directed SIGINT can land: it is
    blocked in the calling (main) thread and every thread started after, and
    taken there by a watcher in `signal.sigwait`; a thread started before
    (numpy's BLAS pool, say) does not block it, and there CPython's C-level
    handler writes it to a wakeup pipe (`signal.set_wakeup_fd`) that a second
    watcher reads. Neither needs the main thread, whose Python-level handler
    would only run once XLA hands it back. Where signal masks are not
    available (Windows), the handler and the pipe do the same."""
    signal.signal(signal.SIGINT, _handler)
    if hasattr(signal, "siginterrupt"):
        signal.siginterrupt(signal.SIGINT, False)  # system calls the signal lands in restart
    r, w = os.pipe()
    os.set_blocking(w, False)
    signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    threading.Thread(target=_watch_wakeup, args=(r,), name="jaxgran-sigint-pipe", daemon=True).start()
    if not hasattr(signal, "pthread_sigmask"):
        return
    signals = {signal.SIGINT}
    signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    threading.Thread(target=_watch, args=(signals,), name="jaxgran-sigint", daemon=True).start()

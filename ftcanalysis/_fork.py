"""Work done in forked processes while this process goes on (kernels compiled, analyses run).

A fork copies only the thread that calls it, and any lock another thread held stays held in
the child; so work is forked only from a process's main thread while no other thread runs, and
the processes started here start no thread in this one (a ``Pipe`` per process, no pool).
"""

import contextlib
import multiprocessing as mp
import os
import signal
import threading

__all__ = ["usable_cores", "can_fork", "die_with_parent", "stops_deferred", "start",
           "start_shares", "map_shares", "calls"]

#: The signals that stop a command (the CLI handles them in the parent only).
_STOPS = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def stops_deferred():
    """Hold SIGINT and SIGTERM inside the block: one that arrives meanwhile is raised again
    when the block ends, with the handlers of before.

    Starting a thread waits on a lock, and a KeyboardInterrupt raised inside that wait can
    leave the lock released twice (``RuntimeError: release unlocked lock``) instead of stopping
    the command cleanly. Python runs signal handlers in the main thread only, so elsewhere this
    does nothing.
    """
    previous = {s: signal.getsignal(s) for s in _STOPS}
    if (threading.current_thread() is not threading.main_thread()
            or any(h is None for h in previous.values())):    # a handler not set from Python
        yield
        return
    caught = []
    for s in _STOPS:
        signal.signal(s, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if caught:
            signal.raise_signal(caught[0])


def usable_cores():
    """The cores this process may run on (1 where the platform cannot tell)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1


def can_fork():
    """Whether work may be forked from here: ``fork`` exists, at least two cores are usable,
    and this is a main process whose main thread is its only thread."""
    return ("fork" in mp.get_all_start_methods() and usable_cores() >= 2
            and mp.parent_process() is None
            and threading.current_thread() is threading.main_thread()
            and threading.active_count() == 1)


def die_with_parent(parent):
    """Make this (child) process die with its parent ``parent`` (a pid): ``kill -9`` of a
    command must not leave its workers running (Linux's ``PR_SET_PDEATHSIG``)."""
    import ctypes
    import sys

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL))     # PR_SET_PDEATHSIG: killed with the parent
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:                       # the parent died before that took effect
        os._exit(1)


def _child(func, share, send, parent):
    # Ctrl-C reaches the whole process group: the parent handles it and this process ends with
    # the parent; SIGTERM (how the parent ends it at exit) ends it without a handler's traceback.
    # Both were blocked across the fork (start), so the parent's handlers never run here.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOPS)
    die_with_parent(parent)
    try:
        result = (True, func(share))
    except BaseException:           # noqa: BLE001 - the parent does this share itself
        result = (False, None)
    send.send(result)
    send.close()


def start(func, shares):
    """Start ``func(share)`` for each share in a forked process of its own.

    Returns ``collect()``, which waits for the processes and returns their results in the order
    of ``shares``; a share whose process failed (an exception, a signal) gives ``None``, and the
    caller does it itself, so that its error is raised where it can be reported. The processes
    end with this one, even when it is killed.
    """
    ctx = mp.get_context("fork")
    running = []
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)    # held until after the forks
    try:
        for share in shares:
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(func, share, send, os.getpid()),
                               daemon=True)
            proc.start()
            send.close()
            running.append((proc, recv))
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def collect():
        out = []
        for proc, recv in running:
            try:
                ok, value = recv.recv()
            except (EOFError, OSError):
                ok, value = False, None
            recv.close()
            proc.join()
            out.append(value if ok else None)
        return out

    return collect


def calls(jobs):
    """``[func(*args) for func, args in jobs]``."""
    return [func(*args) for func, args in jobs]


def start_shares(jobs, run=calls, workers=None):
    """Start ``run(jobs)``, the jobs dealt out round-robin in up to ``workers`` shares (default:
    the usable cores), each share run by ``run`` in a forked process where :func:`can_fork`.
    Returns ``collect()``, which waits for them and returns the results in the order of
    ``jobs``; where nothing is forked, ``collect()`` runs the jobs in this process. A forked
    process reads its jobs from the memory it shares with this one (nothing is sent to it) and
    sends back their results; a share whose process failed is run here. ``run`` must give one
    result per job, independent of how the jobs are split."""
    workers = min(usable_cores() if workers is None else workers, len(jobs))
    if workers < 2 or not can_fork():
        return lambda: run(jobs)
    shares = [jobs[w::workers] for w in range(workers)]
    finish = start(run, shares)

    def collect():
        out = [None] * len(jobs)
        for w, (share, done) in enumerate(zip(shares, finish())):
            out[w::workers] = run(share) if done is None else done
        return out

    return collect


def map_shares(jobs, run=calls, workers=None):
    """``run(jobs)`` in forked processes (:func:`start_shares`), waiting for them."""
    return start_shares(jobs, run, workers)()

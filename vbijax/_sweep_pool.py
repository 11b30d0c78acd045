"""Worker processes for ``vbijax.sweep``: one per core, each running whole chunks of the same program.

A sweep's chunk is one single-threaded kernel, and two such programs cannot
run side by side in one process: jaxlib's CPU runtime can wedge them
(CHANGELOG, docs' performance page). Separate processes, each pinned to one
core, run them side by side, at 1.95× the throughput of one on the 2-core
benchmark machine. ``vbijax.sweep(..., workers=...)`` hands its chunks to a
pool of such workers (``vbijax._sweep_worker``): the caller's process keeps
the store, its lock and the progress bar, sends each worker the sweep's
program once and then the scenarios of one chunk at a time, and copies each
finished chunk out of the worker's output slot, a file in shared memory
(``/dev/shm``), into the result or the store. Each worker holds two chunks,
so that it computes one while the other is copied out.

The pool is started on first use and kept for the session (a worker's
start, importing JAX, costs about 1 s, and each compiles its program once);
``shutdown_workers()`` ends it, as does the interpreter's exit. A worker
compiles the same program as the caller's process would, so the results
are those of an in-process sweep, and a store filled by workers resumes
bit-identically.
"""

from __future__ import annotations

import atexit
import os
import pickle
import socket
import subprocess
import sys
import tempfile
from collections import deque
from multiprocessing.connection import Connection, wait

import numpy as np

#: Below this many crossing-steps (scenarios × steps, each weighed by ``step_work``) still to run,
#: "auto" runs a sweep in-process: about 0.5 s of work at the benchmark's in-process rate, under what
#: starting the workers costs.
AUTO_MIN_WORK = 10**6
#: n_modes × n_contacts of the crossing-step ``AUTO_MIN_WORK`` counts: the benchmark's half car (two
#: axles) on its default basis at Δt = 1 ms (15 modes).
REFERENCE_STEP_WORK = 30


def step_work(n_modes: int, n_contacts: int) -> float:
    """A crossing-step's work in the benchmark's steps (at least 1): a step costs O(n_modes · n_contacts)
    (docs' theory page), so ``n_modes·n_contacts / REFERENCE_STEP_WORK``. A deck's full car on 30 modes
    weighs 4 (measured: one of its crossing-steps in a sweep costs about 15 of the half car's, the
    per-scenario eigensolve included)."""
    return max(1.0, n_modes * n_contacts / REFERENCE_STEP_WORK)

_POOL: list | None = None


def available_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity), in order."""
    return sorted(os.sched_getaffinity(0))


class SetupError(RuntimeError):
    """The workers could not take a sweep's inputs (e.g. a class that a fresh interpreter cannot import)."""


def check_workers(workers) -> None:
    """``workers`` is ``"auto"`` or an int >= 1, else a ``ValueError`` naming it."""
    if workers == "auto":
        return
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f'workers: must be "auto" or an int >= 1, got {workers!r}')


def resolve_workers(workers, *, n_chunks: int, work: int, in_process_only: str | None) -> int:
    """The number of worker processes for a sweep (1: in-process).

    ``workers``: an int ≥ 1, or ``"auto"``: ``VBIJAX_SWEEP_WORKERS`` if set,
    else one per CPU of the affinity, and 1 when the sweep has fewer than
    two chunks per worker or fewer than ``AUTO_MIN_WORK`` crossing-steps to
    run (``work``, each weighed by ``step_work``), or when ``in_process_only`` names a reason (another backend than
    the CPU, given devices, a multi-process job). Never more workers than
    chunks.
    """
    if workers == "auto":
        env = os.environ.get("VBIJAX_SWEEP_WORKERS")
        n = _env_workers(env) if env else len(available_cpus())
        if in_process_only or work < AUTO_MIN_WORK or n_chunks < 2 * n:
            return 1
        return n
    check_workers(workers)
    if workers > 1 and in_process_only:
        raise ValueError(f"workers: {workers} worker processes cannot run this sweep ({in_process_only}); "
                         f"use workers=1")
    return int(min(workers, max(n_chunks, 1)))


def _env_workers(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"VBIJAX_SWEEP_WORKERS: must be an int >= 1, got {value!r}")
    return n


class _Worker:
    """One worker process and the parent's end of its socket."""

    def __init__(self, cpu: int):
        parent, child = socket.socketpair()
        env = dict(os.environ, JAX_PLATFORMS="cpu",
                   PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        # Pinned before anything is imported: importing vbijax starts JAX, whose threads keep the affinity
        # they start with.
        code = (f"import os; os.sched_setaffinity(0, {{{cpu}}}); "
                f"from vbijax._sweep_worker import main; main({child.fileno()})")
        self.cpu = cpu
        self.process = subprocess.Popen([sys.executable, "-c", code], pass_fds=(child.fileno(),), env=env,
                                        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        child.close()
        self.conn = Connection(parent.detach())
        self.slots = (_Slot(), _Slot())

    def send(self, msg) -> None:
        self.conn.send_bytes(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))

    def receive(self):
        """The worker's next answer; a ``RuntimeError`` with its traceback if it failed or ended."""
        try:
            msg = self.conn.recv()
        except (EOFError, OSError):
            code = self.process.poll()
            raise RuntimeError(f"sweep worker on CPU {self.cpu} (pid {self.process.pid}) ended unexpectedly"
                               f" (exit code {code})") from None
        if msg[0] == "error":
            raise RuntimeError(f"sweep worker on CPU {self.cpu} failed:\n{msg[1]}")
        return msg

    def close(self, kill: bool = False) -> None:
        """End the worker: asked to exit (after the chunks it holds), or killed at once."""
        if kill:
            self.process.kill()
        else:
            try:
                self.send(("exit",))
            except OSError:
                pass
        self.conn.close()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for slot in self.slots:
            slot.remove()


def pool(n: int) -> list:
    """``n`` live workers, one per CPU of the affinity in turn: the session's pool, started or resized."""
    global _POOL
    if _POOL is not None and (len(_POOL) != n or any(w.process.poll() is not None for w in _POOL)):
        shutdown_workers()
    if _POOL is None:
        cpus = available_cpus()
        _POOL = [_Worker(cpus[k % len(cpus)]) for k in range(n)]
    return _POOL


def shutdown_workers(kill: bool = False) -> None:
    """End the sweep workers of this session, if any (a later sweep starts new ones); ``kill``: at once,
    without letting them finish the chunks they hold."""
    global _POOL
    workers, _POOL = _POOL, None
    for w in workers or ():
        w.close(kill)


atexit.register(shutdown_workers)


def slot_layout(layout: dict) -> tuple[dict, int]:
    """``{channel: (offset, shape, dtype)}`` of one chunk's outputs packed in a slot, and the slot's bytes."""
    packed, offset = {}, 0
    for name, (shape, dtype) in layout.items():
        packed[name] = (offset, tuple(int(d) for d in shape), np.dtype(dtype).str)
        offset += -(-int(np.prod(shape)) * np.dtype(dtype).itemsize // 64) * 64
    return packed, max(offset, 64)


def slot_views(buffer, packed: dict) -> dict:
    """The channels of a slot: arrays on ``buffer`` (a mapped slot file) at their ``packed`` offsets."""
    return {name: np.ndarray(shape, dtype=dtype, buffer=buffer, offset=offset)
            for name, (offset, shape, dtype) in packed.items()}


class _Slot:
    """One chunk's outputs: a file in shared memory (``/dev/shm``), mapped here and by its worker.

    Kept for the pool's life and grown when a sweep's chunks need more, so
    that its pages are allocated once, not once per sweep.
    """

    def __init__(self):
        self.path, self.size, self.buffer = None, 0, None

    def ensure(self, size: int) -> None:
        if size <= self.size:
            return
        self.remove()
        fd, self.path = tempfile.mkstemp(prefix="vbijax-sweep-", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        os.ftruncate(fd, size)
        os.close(fd)
        self.size, self.buffer = size, np.memmap(self.path, dtype=np.uint8, mode="r", shape=(size,))

    def remove(self) -> None:
        if self.path is not None:
            self.buffer = None
            os.unlink(self.path)
            self.path, self.size = None, 0


def _set_up(workers, shared, program, packed: dict, size: int) -> None:
    """Send each worker the sweep's program and its slots (grown to ``size`` bytes) with the outputs'
    ``packed`` layout; a ``SetupError`` if one cannot take them."""
    for w in workers:
        for slot in w.slots:
            slot.ensure(size)
        try:
            w.send(("setup", shared, program, ([slot.path for slot in w.slots], packed)))
        except (pickle.PicklingError, TypeError, AttributeError) as err:  # e.g. a lambda among the inputs
            raise SetupError(f"the inputs cannot be pickled: {err}") from err
    for w in workers:
        try:
            w.receive()
        except RuntimeError as err:
            raise SetupError(str(err).splitlines()[-1]) from err


def run_chunks(n_workers: int, shared, program, layout: dict, todo, chunk_args, finish, progress) -> None:
    """Run chunks ``todo`` of ``crossings(*shared, *chunk_args(i), program=program)`` on ``n_workers`` worker
    processes; ``finish(i, outputs)`` gets each chunk's outputs (views of its slot, valid during the
    call) in the caller's process, in the order they finish, and ``progress()`` is called after each.

    ``layout``: ``{channel: (shape, dtype)}`` of one chunk's outputs. On any
    failure the pool is ended (its workers may still hold chunks) and the
    failure raised.
    """
    workers = pool(n_workers)
    packed, size = slot_layout(layout)
    try:
        _set_up(workers, shared, program, packed, size)
        queue, held = deque(todo), {}

        def give(k: int, slot: int) -> None:
            if queue:
                i = queue.popleft()
                workers[k].send(("chunk", i, slot, chunk_args(i)))
                held[k] = held.get(k, 0) + 1

        for k in range(len(workers)):
            for slot in range(2):
                give(k, slot)
        by_conn = {w.conn: k for k, w in enumerate(workers)}
        while any(held.values()):
            for conn in wait([workers[k].conn for k, c in held.items() if c]):
                k = by_conn[conn]
                _, i, slot = workers[k].receive()
                held[k] -= 1
                finish(i, slot_views(workers[k].slots[slot].buffer, packed))
                give(k, slot)  # the slot is free again: its next chunk, while the worker runs its other one
                progress()
    except BaseException:
        shutdown_workers(kill=True)
        raise

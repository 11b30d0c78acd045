"""A sweep's worker process: runs chunks of the sweep's batched program on one core.

Started by ``vbijax._sweep_pool`` as ``python -c "...main(fd)"`` (not
through ``multiprocessing``, which would re-run the caller's ``__main__``),
pinned to one CPU before anything imports JAX (threads keep the affinity
they start with), it answers the messages of the socket ``fd``, each a
pickled tuple:

* ``("setup", shared, program, (paths, layout))``: the sweep's shared
  arguments and static ``Program`` of ``vbijax._sweep.crossings``, the
  paths of its two output slots (files in shared memory) and the layout of
  a chunk's outputs in a slot; answered ``("ready",)``;
* ``("chunk", i, slot, args)``: runs chunk ``i`` with its per-scenario
  ``args`` and copies its outputs into ``slot``; answered ``("done", i, slot)``;
* ``("exit",)``, or the socket closed: the process ends.

A failure is answered ``("error", traceback)`` and the worker goes on.
"""

from __future__ import annotations

import pickle
import traceback


def _open_slots(slots, mapped: dict) -> list:
    """The output slots ``(paths, packed layout)`` as ``[{channel: writable array}]``; each file is mapped
    once (``mapped``: path → map), so that its pages are touched once per worker, not once per sweep."""
    import numpy as np

    from vbijax._sweep_pool import slot_views

    paths, packed = slots
    for stale in set(mapped) - set(paths):
        del mapped[stale]
    for path in paths:
        if path not in mapped:
            mapped[path] = np.memmap(path, dtype=np.uint8, mode="r+")
    return [slot_views(mapped[path], packed) for path in paths]


def _serve(conn) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    from vbijax._sweep import crossings

    state, mapped = None, {}
    while True:
        try:
            msg = pickle.loads(conn.recv_bytes())
        except EOFError:
            return
        except Exception:  # an unpicklable input (e.g. a class defined in the caller's __main__)
            conn.send(("error", traceback.format_exc()))
            continue
        try:
            if msg[0] == "exit":
                return
            if msg[0] == "setup":
                _, shared, program, slots = msg
                state = (shared, program, _open_slots(slots, mapped))
                conn.send(("ready",))
            elif msg[0] == "chunk":
                _, i, slot, args = msg
                shared, program, views = state
                out = jax.device_get(crossings(*shared, *args, program=program))
                for name, dest in views[slot].items():
                    dest[...] = out[name]
                conn.send(("done", i, slot))
        except Exception:
            conn.send(("error", traceback.format_exc()))


def main(fd: int) -> None:
    """Serve the sweep messages of socket ``fd`` (module docstring); the caller has pinned the process."""
    from multiprocessing.connection import Connection

    conn = Connection(fd)
    try:
        _serve(conn)
    except OSError:  # the sweep's process has gone (its socket closed while answering): nothing to tell
        pass
    finally:
        conn.close()

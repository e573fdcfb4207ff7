"""One object in a spawned process of its own, its methods called over a pipe.

`Child(factory, args)` starts a process that builds `factory(*args)` and answers each
`call(method, *payload)` with that method's result, or raises the error it raised (with the
child's traceback as a note). The process is spawned, not forked: a fork would inherit the
parent's libsumo, which holds one simulation per process. It dies with the process that started
it and leaves Ctrl-C to it (`collect.orphans.start_worker`); `stop` ends it, closing the object
first. The environment processes of a vector (`collect.vector.ProcessEnvs`) and a simulation
moved out of a busy process (`collect.sim.ProcessSim`) are children; neither imports torch.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from collections.abc import Callable
from typing import Any

from collect.orphans import start_worker
from lake.writer import abort_unfinished

STOP = None  # the method name that ends the child (no object's method is called None)
JOIN_S = 10.0  # how long `stop` waits for the child to close its object before killing it

# what the child answers: ("ok", the method's result) or ("error", (the error, its traceback))
Answer = tuple[str, Any]


class ChildDied(RuntimeError):
    """The child process ended without answering."""


def _serve(conn: Any, factory: Callable[..., Any], args: tuple, parent: int) -> None:
    """The child: `factory(*args)`, its methods called over `conn` until STOP; closed at the end."""
    start_worker(parent)
    served = factory(*args)
    try:
        while True:
            method, payload = conn.recv()
            if method is STOP:
                break
            try:
                conn.send(("ok", getattr(served, method)(*payload)))
            except Exception as e:  # noqa: BLE001 - handed to the parent, which raises it
                conn.send(("error", (e, traceback.format_exc())))
    finally:
        served.close()
        abort_unfinished()  # a writer a SIGTERM stopped before its owner held it
        conn.close()


def result(answer: Answer) -> Any:
    """The value of a child's answer, or its error raised here."""
    status, value = answer
    if status == "error":
        error, trace = value
        error.add_note(f"in the child process:\n{trace}")
        raise error
    return value


class Child:
    """`factory(*args)` in a spawned process of its own (`factory` and `args` must pickle)."""

    def __init__(self, factory: Callable[..., Any], args: tuple) -> None:
        ctx = mp.get_context("spawn")
        self._conn, theirs = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve, args=(theirs, factory, args, os.getpid()), daemon=True
        )
        self._proc.start()
        theirs.close()
        self._unread = 0  # answers sent and not read yet (one a call, more if one was interrupted)

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def send(self, method: str, *payload: Any) -> None:
        """Ask for `method(*payload)`; `answer` reads the reply (K children then work at once)."""
        try:
            self._conn.send((method, payload))
        except OSError:
            raise ChildDied(f"the child process ended before {method}") from None
        self._unread += 1

    def answer(self, method: str) -> Answer:
        """The answer to the last `send`. Those to calls interrupted before their answer was read
        (Ctrl-C in this process: the child ignores it and answers) are read first, and dropped."""
        try:
            while True:
                answer = self._conn.recv()
                self._unread -= 1
                if self._unread == 0:
                    return answer
        except (EOFError, OSError):
            raise ChildDied(
                f"the child process died during {method} (a script that starts one needs the "
                "`if __name__ == '__main__':` guard of multiprocessing's spawn; see its stderr)"
            ) from None

    def call(self, method: str, *payload: Any) -> Any:
        self.send(method, *payload)
        return result(self.answer(method))

    def stop(self, terminate: bool = False) -> None:
        """End the child: it closes its object and exits (`terminate`: SIGTERM first, for a
        child stopped in the middle of a call); killed if it has not within JOIN_S."""
        self.ask_to_stop(terminate)
        self.wait()

    def ask_to_stop(self, terminate: bool = False) -> None:
        """`stop`'s first half, so that K children close their objects at once."""
        if terminate:
            self._proc.terminate()
        try:
            self._conn.send((STOP, ()))
        except OSError:
            pass

    def wait(self) -> None:
        """`stop`'s second half."""
        self._proc.join(timeout=JOIN_S)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()

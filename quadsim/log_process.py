"""The run's log writers in a process of their own, beside the one that steps MuJoCo.

A control loop that holds Python's GIL while it steps (a Python loop calling ``mj_step``, as
:func:`quadsim.control.loop.run` does for a controller of the user's) leaves a writer thread no
time to encode: the MCAP and Rerun encoding (some 30 ms per simulated second,
docs/performance.md) adds to the stepping core's time. A forked writer process encodes on the
other core: the stepping process only pickles each chunk into a pipe (about 1 ms per
simulated second). The writers are the same objects with the same chunks, so the files'
bytes are those of writing in the stepping process (tests/test_log_process.py). The runs of
``quadsim run`` release the GIL (the compiled model loop, quadsim.control.compiled, and the
servo mode's rollout), so their logs are written on a thread instead, which measured faster;
``Logs(process=True)`` asks for the process.

Where ``fork`` is not available the writers stay in the calling process.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import queue
import signal
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from quadsim.errors import QuadsimError

QUEUE_CHUNKS = 8
"""Chunks that may wait for the writer before the stepping process waits for it [-]: a
bound on the memory the queue holds (about 2 MB a chunk of a one-second trot)."""
PARENT_CHECK = 5.0
"""How often an idle writer checks that the stepping process still lives [s]."""
CLOSE_TIMEOUT = 600.0
"""Longest wait for the writer to finish its files after the last chunk [s]."""


class Writer(Protocol):
    """What the process runs: the run's logs (quadsim.runner._Logs)."""

    busy: dict[str, float]

    def write(self, chunk: Any) -> None:
        """Write one chunk of the record."""

    def close(self, ok: bool) -> dict[str, Path]:
        """Finish the files (complete or not); their paths by kind."""


class LogProcessError(QuadsimError):
    """The writer process stopped without finishing its files."""


def available() -> bool:
    """Whether this platform forks (the writer inherits the model without pickling it)."""
    return "fork" in multiprocessing.get_all_start_methods()


def _serve(make: Callable[[], Writer], inbox: Any, outbox: Any, parent: int) -> None:
    """The writer process: build the writers, write every chunk, close them on request."""
    # Ctrl-C reaches the whole process group: the stepping process handles it and asks for
    # the files to be closed as incomplete; the writer must live to do so.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        writer = make()
    except BaseException as exc:  # noqa: BLE001 - reported to the stepping process
        outbox.put(("error", _portable(exc)))
        return
    outbox.put(("ready", None))
    failed: BaseException | None = None
    while True:
        try:
            kind, payload = inbox.get(timeout=PARENT_CHECK)
        except queue.Empty:
            if os.getppid() != parent:  # the stepping process is gone: .partial files stay
                return
            continue
        if kind == "chunk":
            if failed is None:
                try:
                    writer.write(pickle.loads(payload))
                except BaseException as exc:  # noqa: BLE001
                    failed = exc
                    outbox.put(("error", _portable(exc)))
            continue
        # "close": finish (or mark incomplete) whatever was written.
        try:
            paths = writer.close(ok=bool(payload) and failed is None)
        except BaseException as exc:  # noqa: BLE001
            outbox.put(("error", _portable(exc)))
            paths = None
        outbox.put(("closed", (paths, dict(writer.busy))))
        return


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it pickles, else a LogProcessError with its text and traceback."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        text = "".join(traceback.format_exception(exc))
        return LogProcessError(f"the log writer failed: {exc!r}\n{text}")


class LogProcess:
    """The run's writers (built by ``make`` in a forked process), fed chunk by chunk.

    The interface of the writers themselves: :meth:`write`, :meth:`close`, ``busy``.
    """

    def __init__(self, make: Callable[[], Writer]) -> None:
        ctx = multiprocessing.get_context("fork")
        self._inbox = ctx.Queue(QUEUE_CHUNKS)
        self._outbox = ctx.Queue()
        self._proc = ctx.Process(
            target=_serve,
            args=(make, self._inbox, self._outbox, os.getpid()),
            name="quadsim-logs",
        )
        self._proc.daemon = True
        self._proc.start()
        self._ready = False
        self._closed = False
        self.busy: dict[str, float] = {}
        """Wall time spent in each writer (in its process) [s], known after :meth:`close`."""

    def _message(self, block: bool, timeout: float | None = None) -> tuple[str, Any] | None:
        try:
            return self._outbox.get(block=block, timeout=timeout)
        except queue.Empty:
            return None

    def _check(self) -> None:
        """Raise the writer's error as soon as it reports one (the run stops there)."""
        while (msg := self._message(block=False)) is not None:
            kind, payload = msg
            if kind == "ready":
                self._ready = True
            elif kind == "error":
                raise payload

    def write(self, chunk: Any) -> None:
        """Hand one chunk to the writers (waits only while the queue is full).

        The chunk is pickled here, at once: its arrays may be views of buffers the run goes
        on filling, and the queue's feeder thread would read them later.
        """
        self._check()
        self._put(("chunk", pickle.dumps(chunk, protocol=pickle.HIGHEST_PROTOCOL)), None)

    def _put(self, item: tuple[str, Any], timeout: float | None) -> None:
        """Queue ``item``, waiting while the queue is full and the writer lives.

        Args:
          item: The message.
          timeout: Longest wait [s]; None: no limit.
        """
        waited = 0.0
        while True:
            try:
                self._inbox.put(item, timeout=1.0)
                return
            except queue.Full:
                waited += 1.0
                if not self._proc.is_alive():
                    raise LogProcessError(
                        f"the log writer process died (exit code {self._proc.exitcode})"
                    ) from None
                if timeout is not None and waited >= timeout:
                    raise LogProcessError(
                        f"the log writer took no chunk in {timeout:g} s"
                    ) from None

    def close(self, ok: bool) -> dict[str, Path]:
        """Finish the files (see quadsim.runner._Logs.close) and end the process.

        Raises:
          The writer's error, or LogProcessError: the writer died or did not finish in
            :data:`CLOSE_TIMEOUT`; its files keep their ``.partial`` names.
        """
        if self._closed:
            return {}
        self._closed = True
        error: BaseException | None = None
        paths: dict[str, Path] | None = None
        try:
            if self._proc.is_alive():
                self._put(("close", ok), CLOSE_TIMEOUT)
            waited = 0.0
            while True:
                msg = self._message(block=True, timeout=1.0)
                if msg is None:
                    waited += 1.0
                    if waited >= CLOSE_TIMEOUT:
                        error = error or LogProcessError(
                            f"the log writer did not finish its files in {CLOSE_TIMEOUT:g} s"
                        )
                        break
                    if not self._proc.is_alive() and self._outbox.empty():
                        error = error or LogProcessError(
                            f"the log writer process died (exit code {self._proc.exitcode}); "
                            "its files keep their .partial names"
                        )
                        break
                    continue
                kind, payload = msg
                if kind == "error":
                    error = error or payload
                    if not self._ready:  # it never built its writers: nothing to close
                        break
                elif kind == "ready":
                    self._ready = True
                elif kind == "closed":
                    paths, self.busy = payload
                    break
        except LogProcessError as exc:
            error = error or exc
        finally:
            self._proc.join(timeout=CLOSE_TIMEOUT)
            if self._proc.is_alive():
                self._proc.kill()
            # A writer that died leaves chunks in the pipe: the queue's feeder thread must not
            # hold the interpreter's exit waiting to flush them.
            self._inbox.cancel_join_thread()
            self._inbox.close()
            self._outbox.close()
        if error is not None and ok:
            raise error
        return paths or {}

"""Background jobs: the model runs on a worker thread, Blender stays responsive.

The worker never touches Blender data: it only puts messages on a queue.  A ``bpy.app.timers``
function drains the queue on the main thread, updates the progress shown by the panel and, when the
work is done, calls the job's ``finish`` callback there (which builds the scene and pushes one undo
step).  A cancelled or failed job calls nothing, so the scene stays as it was.

In background mode (``blender -b``, or the bpy module) there is no event loop to run timers, so
:meth:`Job.run_sync` runs the same steps in the calling thread.

One job at a time: :func:`current` is the running one (or None).
"""

from __future__ import annotations

import queue
import threading
import time
import traceback
from collections.abc import Callable

import bpy

POLL_INTERVAL = 0.1

RUNNING, DONE, FAILED, CANCELLED = "RUNNING", "DONE", "FAILED", "CANCELLED"

_current: Job | None = None
_last: Job | None = None


class Job:
    """``work(progress, cancel) -> value`` runs on a worker thread; ``finish(value) -> str`` runs on the
    main thread with the value and returns the message shown to the artist."""

    def __init__(self, title: str, work: Callable, finish: Callable):
        self.title = title
        self.work = work
        self.finish = finish
        self.cancel_event = threading.Event()
        self.queue: queue.Queue = queue.Queue()
        self.state = RUNNING
        self.fraction = 0.0
        self.status = "Starting"
        self.message = ""  # outcome, for the artist
        self.started = time.perf_counter()
        self.elapsed = 0.0
        self.thread: threading.Thread | None = None

    # -- worker side ---------------------------------------------------------------------------------
    def _progress(self, fraction, message) -> None:
        self.queue.put(("progress", float(fraction), str(message)))

    def _run_worker(self) -> None:
        from lap_model.errors import CancelledError, LapError

        try:
            value = self.work(self._progress, self.cancel_event)
        except CancelledError:
            self.queue.put(("cancelled", None))
        except LapError as e:
            self.queue.put(("failed", str(e)))
        except Exception as e:  # a bug, not the artist's input: keep the details in the console
            traceback.print_exc()
            self.queue.put(
                (
                    "failed",
                    f"LAP Face hit an internal error ({type(e).__name__}: {e}); "
                    f"the system console has the details",
                )
            )
        else:
            if self.cancel_event.is_set():
                self.queue.put(("cancelled", None))
            else:
                self.queue.put(("done", value))

    # -- main thread side ----------------------------------------------------------------------------
    def cancel(self) -> None:
        self.cancel_event.set()
        self.status = "Cancelling"

    @property
    def finished(self) -> bool:
        return self.state != RUNNING

    def drain(self) -> bool:
        """Handle every queued message (main thread).  Returns True once the job is over."""
        while True:
            try:
                item = self.queue.get_nowait()
            except queue.Empty:
                return self.finished
            kind = item[0]
            if kind == "progress":
                self.fraction, self.status = item[1], item[2]
                continue
            self.elapsed = time.perf_counter() - self.started
            if kind == "done" and self.cancel_event.is_set():
                kind = "cancelled"
            if kind == "done":
                try:
                    self.message = self.finish(item[1])
                    self.state = DONE
                except Exception as e:
                    from lap_model.errors import LapError

                    if not isinstance(e, LapError):
                        traceback.print_exc()
                    self.state, self.message = FAILED, f"{self.title} failed while building the scene: {e}"
            elif kind == "cancelled":
                self.state, self.message = CANCELLED, f"{self.title} cancelled; the scene is unchanged"
            else:
                self.state, self.message = FAILED, item[1]
            self.fraction = 1.0
            return True

    def run_sync(self) -> Job:
        """Run to the end in this thread (background mode and scripts)."""
        self._run_worker()
        self.drain()
        return self


def current() -> Job | None:
    return _current


def last() -> Job | None:
    return _last


def _tag_redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def reset(running: Job | None = None) -> None:
    """Forget the last job and take ``running`` as the running one (None: nothing runs): a fresh start."""
    global _current, _last
    _current, _last = running, None


def tick():
    """The timer's callback: drain the running job once; the seconds to the next call, None when done."""
    global _current, _last
    job = _current
    if job is None:
        return None
    over = job.drain()
    _tag_redraw()
    if over:
        _last, _current = job, None
        return None
    return POLL_INTERVAL


def start(job: Job) -> Job:
    """Start ``job`` on a worker thread; the timer drains it.  RuntimeError if one is running."""
    global _current
    if _current is not None:
        raise RuntimeError("a LAP Face job is already running")
    _current = job
    job.thread = threading.Thread(target=job._run_worker, name=f"LAP Face: {job.title}", daemon=True)
    job.thread.start()
    bpy.app.timers.register(tick, first_interval=POLL_INTERVAL)
    return job


def run(job: Job) -> Job:
    """Run ``job`` synchronously and remember it as the last job (its outcome shows in the panel)."""
    global _last
    if _current is not None:
        raise RuntimeError("a LAP Face job is already running")
    job.run_sync()
    _last = job
    return job


@bpy.app.handlers.persistent
def _on_load_pre(*_args):
    """Loading another file: a running job must not build into it."""
    global _current
    job = _current
    if job is not None:
        job.cancel()
        job.finish = lambda value: "cancelled: another file was loaded"
        _current = None
        if bpy.app.timers.is_registered(tick):
            bpy.app.timers.unregister(tick)


def register() -> None:
    if _on_load_pre not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister() -> None:
    global _current
    if _current is not None:
        _current.cancel()
        _current = None
    if bpy.app.timers.is_registered(tick):
        bpy.app.timers.unregister(tick)
    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)

"""Test support for the bag recorder: closing it on signals.

Used by the crash tests' child processes, which record outside ROS (the recorder node gets
its shutdown from rclpy's signal handling and closes in its ``finally``).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Sequence
from types import FrameType

from heeltoe_recording.bag_recorder import SplitBagRecorder


def install_close_on_signals(
    recorder: SplitBagRecorder, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
) -> None:
    """On any of ``signals``, close ``recorder`` (after a write in progress), then act as before.

    "As before" is the handler that was installed: a callable one is called (SIGINT's
    default raises KeyboardInterrupt), ``SIG_DFL`` terminates the process by the
    signal, ``SIG_IGN`` does nothing. Call from the main thread.
    """
    previous = {signum: signal.getsignal(signum) for signum in signals}
    received: list[int] = []

    def chain(signum: int, frame: FrameType | None) -> None:
        handler = previous[signum]
        if callable(handler):
            handler(signum, frame)
        elif handler == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if recorder.closed:
            chain(signum, frame)
            return
        received.append(signum)
        recorder.request_close()

    def after_close() -> None:
        # Deliver the signal again: the handler above now finds the recorder closed and chains.
        if received:
            os.kill(os.getpid(), received.pop())

    recorder.after_requested_close = after_close
    for signum in signals:
        signal.signal(signum, on_signal)

"""TensorBoard scalars with tensorboardX's event-file writer (`events.out.tfevents.*`, which
TensorBoard reads like its own): its protos, framing and CRCs, written synchronously."""

from __future__ import annotations

import math
import os
import pathlib
import time

from tensorboardX.event_file_writer import EventsWriter
from tensorboardX.proto import event_pb2
from tensorboardX.summary import scalar


class ScalarWriter:
    """Appends scalars to an event file in `directory`; each `write` reaches the disk before it
    returns, so a killed run's board holds every iteration it logged."""

    def __init__(self, directory: str | os.PathLike):
        directory = pathlib.Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        self._events = EventsWriter(str(directory / "events"))
        self._events.flush()
        self.path = pathlib.Path(self._events._file_name)

    def write(self, step: int, scalars: dict[str, float | None]) -> None:
        """One iteration's scalars at `step`; None and non-finite values (an iteration where no
        episode ended has no success) are left out, a gap in TensorBoard's curve."""
        now = time.time()
        for tag, value in scalars.items():
            if value is not None and math.isfinite(value):
                self._events.write_event(event_pb2.Event(
                    wall_time=now, step=step, summary=scalar(tag, float(value))))
        self._events.flush()

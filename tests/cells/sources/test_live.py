"""A recorded source fed as a live sensor (``--live``): at its recorded pace, the oldest
frames dropped and counted when the reader is slower, the stream ending after the last."""

import time

import numpy as np
import pytest

from cells.sources.base import FrameSource, Sample
from cells.sources.live import LiveFeed
from cells.types import PointCloud


class _Recorded(FrameSource):
    """20 frames 10 ms apart."""

    def count(self):
        return 20

    def read(self, index):
        if index >= 20:
            raise IndexError(index)
        return Sample(None, PointCloud(np.full((1, 3), index, np.float32)), None,
                      100.0 + index * 0.01)


def test_a_slow_reader_gets_the_newest_frames_and_the_rest_are_counted():
    feed = LiveFeed(_Recorded(), rate=30.0, depth=1)
    feed.open()
    got = []
    try:
        while True:
            try:
                sample = feed.read(0)
            except IndexError:
                break
            got.append(int(sample.cloud.points[0, 0]))
            time.sleep(0.05)  # five frames' time
    finally:
        feed.close()
    received, dropped = feed.counts()
    assert received == 20 and dropped > 8
    assert len(got) == received - dropped
    assert got == sorted(got) and got[-1] == 19  # in order, ending with the last frame


def test_the_pace_is_the_recording_s():
    feed = LiveFeed(_Recorded(), rate=30.0, depth=20)
    t0 = time.monotonic()
    feed.open()
    try:
        for _ in range(20):
            feed.read(0)
    finally:
        feed.close()
    assert time.monotonic() - t0 == pytest.approx(0.19, abs=0.15)  # 19 gaps of 10 ms
    assert feed.counts() == (20, 0)


def test_a_failing_backend_fails_the_reader():
    class Broken(_Recorded):
        def read(self, index):
            raise OSError("disk gone")

    feed = LiveFeed(Broken(), rate=30.0)
    feed.open()
    try:
        with pytest.raises(OSError, match="disk gone"):
            feed.read(0)
    finally:
        feed.close()

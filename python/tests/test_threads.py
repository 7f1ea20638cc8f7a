"""Sessions on several threads: the GIL is released while the GPU works (a Python
thread keeps running during predict), and concurrent predictions give the same bits as
sequential ones."""

from __future__ import annotations

import threading
import time

import numpy as np


def test_gil_released_during_predict(aw, f16_model, f16_io):
    past = f16_io["past"]
    s = aw.Session(f16_model, 1, 16, 128, channels=4)
    s.predict(past)  # pipelines compiled
    stamps: list[float] = []
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            stamps.append(time.perf_counter())
            for _ in range(200):
                pass

    spinner = threading.Thread(target=spin)
    spinner.start()
    time.sleep(0.02)
    t0 = time.perf_counter()
    s.predict(past)
    t1 = time.perf_counter()
    stop.set()
    spinner.join()
    inside = [t for t in stamps if t0 <= t <= t1]
    edges = [t0, *inside, t1]
    gap = max(b - a for a, b in zip(edges, edges[1:]))
    # Holding the GIL would leave one gap as long as the native call; released, the
    # spinner ticks all through it (gaps of a few switch intervals at most).
    assert t1 - t0 > 0.02, "predict too short to tell"
    assert gap < 0.5 * (t1 - t0), (gap, t1 - t0, len(inside))


def test_threads_agree_with_sequential(aw, f16_model, f16_io):
    past = f16_io["past"]
    sessions = [aw.Session(f16_model, 1, 16, 128, channels=4) for _ in range(2)]
    want = sessions[0].predict(past)[0]
    results = [None, None]

    def work(i):
        results[i] = sessions[i].predict(past)[0]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        np.testing.assert_array_equal(r, want)

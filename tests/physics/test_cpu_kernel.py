"""The fused kernels' shared machinery: the build cache and the thread helpers."""

from __future__ import annotations

import ctypes
import shutil
import threading
import time

import pytest
import torch

from torchsoft.physics import cpu_kernel


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs a C++ compiler")
def test_editing_an_included_header_rebuilds_the_kernel(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCHSOFT_CACHE", str(tmp_path / "cache"))
    (tmp_path / "value.h").write_text("inline int value() { return 1; }\n")
    source = tmp_path / "kernel.cpp"
    source.write_text('#include "value.h"\nextern "C" int answer() { return value(); }\n')

    def answer() -> int:
        cpu_kernel.build.cache_clear()
        lib = cpu_kernel.build(source)
        assert lib is not None
        lib.answer.restype = ctypes.c_int
        return lib.answer()

    assert answer() == 1
    (tmp_path / "value.h").write_text("inline int value() { return 2; }\n")
    assert answer() == 2  # a stale cached build would still say 1
    cpu_kernel.build.cache_clear()


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs a C++ compiler")
def test_the_first_build_says_so_in_one_line_and_a_cached_one_is_silent(tmp_path, monkeypatch,
                                                                        capfd):
    monkeypatch.setenv("TORCHSOFT_CACHE", str(tmp_path / "cache"))
    source = tmp_path / "kernel.cpp"
    source.write_text('extern "C" int answer() { return 3; }\n')
    for _ in range(2):
        cpu_kernel.build.cache_clear()
        assert cpu_kernel.build(source) is not None
    cpu_kernel.build.cache_clear()
    err = capfd.readouterr().err.splitlines()
    assert err == [f"torchsoft: compiling the C++ kernel {tmp_path.name}/kernel.cpp (first use, "
                   f"about 10 s) into {tmp_path / 'cache'}"]


def test_balanced_spans_cover_the_items_once_and_cut_at_equal_cost():
    assert cpu_kernel.balanced([], 2) == []
    for count, parts in ((1, 2), (3, 2), (4, 3), (10, 4), (25, 2), (7, 7), (750, 2)):
        spans = cpu_kernel.balanced([None] * count, parts, offset=5)
        assert [i for lo, hi in spans for i in range(lo, hi)] == list(range(5, 5 + count))
        assert len(spans) == min(parts, count)
        assert max(hi - lo for lo, hi in spans) - min(hi - lo for lo, hi in spans) <= 1
    # thirteen robots that cost 56 a step and twelve that cost 42.5: the first span takes
    # eleven of them, where the two halves' costs meet (616 and 622)
    assert cpu_kernel.balanced([56.0] * 13 + [42.5] * 12, 2) == [(0, 11), (11, 25)]
    assert cpu_kernel.balanced([5.0, 1, 1, 1, 1, 1], 2) == [(0, 1), (1, 6)]


def test_tiles_of_a_small_batch_follow_the_measured_cost(monkeypatch):
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)
    tiles = cpu_kernel.Tiles([100] * 20, tile=16)
    assert tiles.at(0) == [(0, 10, 100), (10, 10, 100)]  # nothing measured: by count

    def call(b0: int, nb: int, k: int, steps: int) -> None:  # the first ten cost 3x
        time.sleep(1e-4 * steps * sum(3 if b < 10 else 1 for b in range(b0, b0 + nb)))

    for _ in range(4):
        tiles.run(call, 0, 10)
    (b0, nb, _), (b1, nb1, _) = tiles.at(0)
    assert b0 == 0 and b1 == nb and nb + nb1 == 20
    assert 5 <= nb <= 8  # the balanced cut is at 6.7 robots of cost 3 to 13.3 of cost 1
    seen = []
    tiles.run(lambda b0, nb, k, steps: seen.extend(range(b0, b0 + nb)), 0, 10)
    assert sorted(seen) == list(range(20))  # every robot once


def test_a_small_batch_runs_in_segments_and_a_large_one_each_tile_to_its_end(monkeypatch):
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)
    seg = cpu_kernel.Tiles.SEGMENT
    small = cpu_kernel.Tiles([seg // 2] * 10 + [3 * seg] * 10, tile=16)
    calls = []
    small.run(lambda b0, nb, k, steps: calls.append((b0, nb, k, steps)), 0, 3 * seg + 7)
    steps = {b: 0 for b in range(20)}
    for b0, nb, k, n in calls:
        assert k % seg == 0 and n <= seg  # re-cut every SEGMENT steps
        for b in range(b0, b0 + nb):
            steps[b] += n
    # robots run at least to their end, in whole calls of their tiles, never past the call
    assert all(seg // 2 <= steps[b] <= seg for b in range(10))
    assert all(steps[b] == 3 * seg for b in range(10, 20))
    ends = [100 + 10 * b for b in range(100)]  # eight tiles of 13 robots (the last 9)
    large = cpu_kernel.Tiles(ends, tile=16)
    calls = []
    monkeypatch.setattr(cpu_kernel, "parallel",
                        lambda one, items, threads=None: [one(*t) for t in items])
    large.run(lambda b0, nb, k, steps: calls.append((b0, nb, k, steps)), 0, 10**4)
    assert sorted(b for b0, nb, _, _ in calls for b in range(b0, b0 + nb)) == list(range(100))
    for b0, nb, k, n in calls:  # one call a tile, to its longest robot's end
        assert k == 0 and n == max(ends[b0:b0 + nb])
    work = [nb * n for _, nb, _, n in calls]
    assert work == sorted(work, reverse=True)  # the longest first


def test_parallel_runs_each_item_on_the_pool():
    seen, names = [], set()

    def call(lo, hi):
        seen.append((lo, hi))
        names.add(threading.current_thread().name)

    cpu_kernel.parallel(call, [(0, 3), (3, 5)], threads=2)
    assert sorted(seen) == [(0, 3), (3, 5)]
    assert all(n.startswith("torchsoft-native") for n in names)


def test_parallel_waits_for_running_calls_before_raising():
    # Ctrl-C (or a failing call) must not return to the caller while a kernel still
    # writes into its tensors: the caller would free them under the kernel.
    started, done = threading.Event(), threading.Event()

    def call(kind):
        if kind == "fail":  # fails once the other call is surely running (not cancellable)
            assert started.wait(5)
            raise KeyboardInterrupt
        started.set()
        time.sleep(0.3)
        done.set()

    with pytest.raises(KeyboardInterrupt):
        cpu_kernel.parallel(call, [("fail",), ("slow",)], threads=2)
    assert done.is_set()

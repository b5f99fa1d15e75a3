"""The kernel's uniform stream (planner.stream) is numpy's default_rng stream, number by number."""

import numpy as np
import pytest

from iqlsim.planner import kernel, stream


@pytest.mark.parametrize("seed", [0, 1, 7, 2**32 + 5, 2**64 + 3, 123456789012345678901234567890])
def test_the_start_is_the_state_numpy_seeds(seed):
    hi, lo, increment = stream.stream_start(seed)
    state = np.random.PCG64(seed).state["state"]
    assert (int(hi) << 64 | int(lo), increment) == (state["state"], state["inc"])


@pytest.mark.parametrize("seed", [0, 3, 2**40 + 1])
@pytest.mark.parametrize("width", [1, 4, 6, 9, 103])  # 103: the most heuristic tries
def test_rows_are_numpys_rows(seed, width):
    hi, lo, increment = stream.stream_start(seed)
    out = np.empty((2000, width))
    kernel.stream_rows(hi, lo, stream.jumps(increment, width), 2000, out)
    assert np.array_equal(out, np.random.default_rng(seed).random((2000, width)))


def test_rows_go_on_where_they_stopped():
    hi, lo, increment = stream.stream_start(4)
    table = stream.jumps(increment, 5)
    first, second = np.empty((300, 5)), np.empty((200, 5))
    hi, lo = kernel.stream_rows(hi, lo, table, 300, first)
    kernel.stream_rows(hi, lo, table, 200, second)
    assert np.array_equal(np.vstack([first, second]), np.random.default_rng(4).random((500, 5)))

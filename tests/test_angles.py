import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from beliefsim.angles import diff, wrap

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(finite)
def test_wrap_lands_in_half_open_interval_and_is_congruent(a: float) -> None:
    w = wrap(a)
    assert -math.pi <= w < math.pi
    # congruent modulo 2 pi (to the round-off of the input's magnitude)
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))


@given(st.lists(finite, min_size=1, max_size=20))
def test_array_wrap_matches_scalar_wrap(values: list[float]) -> None:
    arr = wrap(np.array(values))
    assert arr.tolist() == [wrap(v) for v in values]


def test_wrap_edges() -> None:
    assert wrap(math.pi) == -math.pi
    assert wrap(-math.pi) == -math.pi
    assert wrap(3 * math.pi) == -math.pi
    assert wrap(0.1) == 0.1  # in range: unchanged, bit for bit
    assert wrap(2 * math.pi + 0.5) == 0.5 or abs(wrap(2 * math.pi + 0.5) - 0.5) < 1e-15
    assert float(wrap(np.array([-1e-20]))[0]) == -1e-20


def test_diff_is_the_short_way_round() -> None:
    assert abs(diff(math.pi - 0.1, -math.pi + 0.1) - (-0.2)) < 1e-12
    assert abs(diff(0.3, 0.1) - 0.2) < 1e-15

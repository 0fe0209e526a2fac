"""The table look-up decimal text against printf (%-formatting), the reference it must equal."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc import nachi as nachi_module
from postproc.decimal_text import decimal_pieces, text_block
from postproc.nachi import NachiPost
from postproc.settings import NachiSettings
from robot.poses import pose_matrix

finite = st.floats(min_value=-2e5, max_value=2e5, allow_nan=False, allow_infinity=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(finite, min_size=1, max_size=40), st.integers(1, 4), st.booleans())
def test_pieces_equal_printf_or_decline(values, decimals, rounded):
    v = np.round(np.array(values), decimals) if rounded else np.array(values)
    got = decimal_pieces(v, decimals, ";")
    want = [f"%.{decimals}f;" % x for x in v.tolist()]
    if got is None:  # declined: only when a value is too large or not on the printed grid
        assert np.any(np.abs(v) >= 1e5) or not rounded
        return
    assert [a + b for a, b in zip(*got)] == want


def test_signs_and_zeros_are_printfs():
    v = np.array([-0.0, 0.0, -0.0001, 0.0002, -1.0, 99999.999, -12.3451])
    heads, tails = decimal_pieces(v, 3)
    assert [a + b for a, b in zip(heads, tails)] == ["%.3f" % x for x in v]
    assert decimal_pieces(np.array([1.0, np.nan]), 3) is None
    assert decimal_pieces(np.array([0.0005]), 3) is None  # half a unit: printf's rounding decides


def test_rows_join_the_columns():
    a = np.array(["x", "y"], dtype=object)
    assert text_block(["<", a, ">"], 2) == "<x>\n<y>"
    assert text_block(["<", a], 2, "\r\n") == "<x\r\n<y"
    assert text_block(["<"], 0) == ""


def test_linear_moves_are_the_text_printf_writes(nachi, rng, monkeypatch):
    """moves_l by table look-up prints the lines its %-formatting path prints for the same moves."""
    poses = pose_matrix(np.column_stack([rng.uniform(-900, 900, (50, 3)), rng.uniform(-179, 179, (50, 3))]))
    speed, zone = rng.uniform(1, 300, 50), rng.choice([-1.0, 0.5, 3.0, 40.0], 50)
    fast = NachiPost(nachi, NachiSettings(number=1, conf_codes={"front/up/flip": "0001"}))
    fast.moves_l(poses, speed, zone, "front/up/flip")
    monkeypatch.setattr(nachi_module, "decimal_pieces", lambda *a, **k: None)
    slow = NachiPost(nachi, NachiSettings(number=1, conf_codes={"front/up/flip": "0001"}))
    slow.moves_l(poses, speed, zone, "front/up/flip")
    assert fast._body.lines() == slow._body.lines() and len(fast._body.lines()) == len(fast._body) >= 50

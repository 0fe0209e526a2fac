"""pipeline.cache: a stage's record (programs, joints and figures) comes back as it was stored."""

from __future__ import annotations

import numpy as np

from pipeline.cache import Cache, content_key


def test_a_record_round_trips_its_texts_arrays_and_json_exactly(tmp_path, rng):
    q = np.round(rng.uniform(-180, 180, (1000, 6)), 4)
    q[0, 0], q[1, 1] = -0.0, np.nan
    value = {
        "files": {"SC300F-01-A.001": "' header\r\nMOVEX A=1P,AC=0,SM=0,M1J,P,(0,0,0,0,0,0),R=5.0,H=1,MS\r\nEND\r\n"},
        "q": q,
        "report": "verification PASSED: 1 move",
        "layer_s": {"0": 1.25, "1": 2.5},
        "warnings": [],
        "ok": True,
        "clearance_mm": None,
    }
    cache = Cache(tmp_path / "cache")
    cache.put("post", "0" * 24, "record", value)
    back = cache.get("post", "0" * 24, "record")
    assert back["files"] == value["files"]
    assert back["q"].dtype == q.dtype and np.array_equal(back["q"], q, equal_nan=True)
    assert np.signbit(back["q"][0, 0])
    assert {k: v for k, v in back.items() if k not in ("files", "q")} == {
        k: v for k, v in value.items() if k not in ("files", "q")
    }
    cache.put("post", "1" * 24, "record", {"files": {}, "n": 3})
    assert cache.get("post", "1" * 24, "record") == {"files": {}, "n": 3}
    cache.put("post", "2" * 24, "record", {"n": 3})
    assert cache.get("post", "2" * 24, "record") == {"n": 3}


def test_content_keys_with_the_arrays_digests_kept_are_the_keys_without():
    """A picture's key made with its arrays' digests kept (the outputs stage hashes one path for many
    pictures) is the key made from the bytes; another array of other values, or another shape or type
    of the same bytes, gives another key."""
    rng = np.random.default_rng(5)
    points, kind = rng.normal(size=(1000, 3)), rng.integers(0, 3, 1000).astype(np.int8)
    memo: dict = {}
    plain = content_key("cell", points, kind, "note", [1, 2])
    assert content_key("cell", points, kind, "note", [1, 2], memo=memo) == plain
    assert content_key("cell", points, kind, "note", [1, 2], memo=memo) == plain  # from the kept digests
    assert len(memo) == 2
    other = points.copy()
    other[500, 1] += 1e-9
    assert content_key("cell", other, kind, "note", [1, 2], memo=memo) != plain
    assert content_key("cell", points.reshape(3000, 1), kind, "note", [1, 2]) != plain
    assert content_key("cell", points.view(np.int64), kind, "note", [1, 2]) != plain
    assert content_key("viewer", points, kind, "note", [1, 2], memo=memo) != plain

"""The result schema: records validate, labels read as names/cells/offsets, bad ones are named."""

from __future__ import annotations

import numpy as np
import pytest

from sanet.runtime.schema import (
    SCHEMA_ID,
    ExpertResult,
    FrameResult,
    check_record,
    class_label,
    frame_message,
    jsonl_records,
)
from sanet.tasks import PATROL


def probs(n: int, k: int) -> np.ndarray:
    p = np.full(n, 0.5 / (n - 1))
    p[k] = 0.5
    return p


def result() -> FrameResult:
    sizes = PATROL.head_sizes()
    e = ExpertResult(3, (1, 2, 10, 20), 0.9, {h: probs(n, 1) for h, n in sizes.items()})
    return FrameResult("cam", 7, 1.5, [e, e], latency_ms=2.0)


def test_records_validate_and_read_like_the_task():
    lines = jsonl_records(PATROL, result())
    assert len(lines) == 2 and lines[0]["schema"] == SCHEMA_ID == "sanet.result/1"
    for r in lines:
        check_record(r)
    heads = lines[0]["heads"]
    assert heads["theta"]["label"] == "E" and heads["action"]["label"] == "stop"
    assert heads["X"]["label"] == 1 and heads["dX"]["label"] == 1 - 17  # offset, not class
    assert class_label(PATROL, "dY", 5) == 0 and lines[0]["decoded"] is None
    msg = frame_message(PATROL, result(), age_ms=3.0, dropped=2)
    check_record(msg)
    assert msg["dropped"] == 2 and len(msg["experts"]) == 2
    empty = jsonl_records(PATROL, FrameResult("cam", 0, 0.0, reason="history"))
    assert empty == [
        {
            "schema": SCHEMA_ID,
            "task": "patrol",
            "source": "cam",
            "frame": 0,
            "stamp": 0.0,
            "found": False,
            "reason": "history",
            "latency_ms": 0.0,
        }
    ]
    check_record(empty[0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"schema": "sanet.result/2"}, "version"),
        ({"schema": "other/1"}, "schema"),
        ({"frame": "7"}, "frame"),
        ({"box": [5, 5, 5, 9]}, "box"),
    ],
)
def test_bad_records_are_named(change, message):
    r = {**jsonl_records(PATROL, result())[0], **change}
    with pytest.raises(ValueError, match=message):
        check_record(r)
    r = jsonl_records(PATROL, result())[0]
    r["heads"]["X"]["index"] = 0
    with pytest.raises(ValueError, match="heads.X"):
        check_record(r)

"""docs/protocol.md's replay section stays true, and replay requests decode as it says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gcs.bus import keys
from gcs.bus.messages import BadRequest, decode_replay_request, decode_reply

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
BLOCK = re.compile(r"<!-- check: ([\w -]+) -->\n```\w+\n(.*?)```", re.S)


def _section() -> str:
    return DOC.read_text().split("## Replay\n", 1)[1].split("\n## ", 1)[0]


def test_replay_request_examples_decode() -> None:
    bodies = [b for tag, b in BLOCK.findall(_section()) if tag == "replay-request"]
    assert len(bodies) >= 2
    actions = {decode_replay_request(b.encode()).action for b in bodies}
    assert actions == {"seek", "speed"}
    replies = [decode_reply(b.encode()) for tag, b in BLOCK.findall(_section()) if tag == "reply"]
    assert replies and all(r.ok for r in replies)
    assert set(replies[0].data) >= {"paused", "speed", "t", "t_start", "t_end", "at_end"}


def test_replay_errors_quoted_in_the_doc_are_the_real_ones() -> None:
    text = " ".join(_section().split())
    for payload in (b'{"action": "seek"}', b'{"action": "speed", "speed": 100}'):
        with pytest.raises(BadRequest) as info:
            decode_replay_request(payload)
        assert str(info.value) in text


@pytest.mark.parametrize(
    ("payload", "words"),
    [
        (b'{"action": "rewind"}', "action"),
        (b'{"action": "seek", "t": "soon"}', "t must be a number"),
        (b'{"action": "speed"}', "speed needs speed"),
        (b'{"action": "pause", "extra": 1}', "unknown field"),
        (b"[1]", "JSON object"),
    ],
)
def test_bad_replay_requests_are_one_line(payload: bytes, words: str) -> None:
    with pytest.raises(BadRequest) as info:
        decode_replay_request(payload)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_empty_request_is_info_and_the_key() -> None:
    assert decode_replay_request(b"").action == "info"
    assert keys.replay("qd1") == "gcs/qd1/replay"

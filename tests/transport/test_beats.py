"""The beat and ask messages (docs/protocol.md): round trips, and every malformed one refused."""

from __future__ import annotations

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aicbba_daemon.transport.beats import (
    MAX_BEAT_BYTES,
    Beat,
    decode_ask,
    decode_beat,
    encode_ask,
    encode_beat,
)
from aicbba_daemon.transport.wire import MissionMismatch, WireError

BEAT = Beat(mission_id="m1", sender=2, digest="0123456789abcdef", rev=3, stamp=1_700_000_000_000)


def test_a_beat_round_trips_and_is_small():
    data = encode_beat(BEAT)
    assert decode_beat(data, mission="m1", n_agents=4) == BEAT
    assert len(data) < 100  # what an idle agent sends four times per heartbeat timeout


def _beat_obj(**kw):
    obj = msgpack.unpackb(encode_beat(BEAT), raw=False)
    obj.update(kw)
    return msgpack.packb(obj, use_bin_type=True)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"sender": 4}, "sender"),
        ({"sender": True}, "sender"),
        ({"d": "0123"}, "d"),
        ({"d": "0123456789ABCDEF"}, "d"),
        ({"rev": -1}, "rev"),
        ({"s": 2**53 + 1}, "s"),
        ({"v": 2}, "v"),
        ({"kind": "bid"}, "kind"),
    ],
)
def test_a_malformed_beat_is_refused_naming_the_field(change, field):
    with pytest.raises(WireError, match=f"^{field}:"):
        decode_beat(_beat_obj(**change), mission="m1", n_agents=4)


def test_a_beat_of_another_mission_is_a_mismatch_and_an_oversize_one_is_refused():
    with pytest.raises(MissionMismatch):
        decode_beat(encode_beat(BEAT), mission="m2", n_agents=4)
    with pytest.raises(WireError, match="^size:"):
        decode_beat(_beat_obj(pad="x" * MAX_BEAT_BYTES), mission="m1", n_agents=4)


def test_an_ask_round_trips_and_bad_indices_are_refused():
    assert decode_ask(encode_ask("m1", (0, 3)), mission="m1", n_agents=4) == (0, 3)
    assert decode_ask(encode_ask("m1"), mission="m1", n_agents=4) == ()
    with pytest.raises(WireError, match="^agents:"):
        decode_ask(encode_ask("m1", (4,)), mission="m1", n_agents=4)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_noise_raises_nothing_but_wire_errors(data):
    for decode in (decode_beat, decode_ask):
        try:
            decode(data, mission="m1", n_agents=4)
        except WireError:
            pass

"""drive_core.cdr: the per-message decoder the nodes' raw subscriptions use."""

import math

import pytest

from drive_core import cdr
from drive_core.errors import BagError

CASES = [
    (cdr.VECTOR3_STAMPED, {"x": 1.5, "y": -2.0, "z": 3.25}),
    (cdr.JOINT_STATE, {"position": 1.0, "velocity": -2.0, "effort": 0.5}),
    (cdr.JOINT_STATE, {"position": 1.0, "velocity": 2.0, "effort": None}),
    (cdr.JOINT_STATE, {"position": None, "velocity": 7.0, "effort": None}),
    (cdr.WRENCH_STAMPED, {"torque_z": 3.0, "force_z": 0.5}),
    (cdr.TEMPERATURE, {"temperature": 21.5, "variance": 0.25}),
    (cdr.CLOCK, {}),
]


@pytest.mark.parametrize("msg_type,values", CASES)
@pytest.mark.parametrize("frame_id", ["", "motor", "a_longer_frame_name"])
def test_decoder_equals_rosbags(msg_type, values, frame_id):
    dec = cdr.decoder(msg_type)
    for t_ns in (0, 123_456_789_012, 4_000 * 10**9 + 1):
        raw = cdr.serializer(msg_type)(t_ns, values, frame_id)
        assert dec(raw) == cdr.deserialize(msg_type, raw)
        assert dec(raw)[0] == t_ns


def test_decoder_keeps_nan_and_alternating_shapes():
    dec = cdr.decoder(cdr.JOINT_STATE)
    ser = cdr.serializer(cdr.JOINT_STATE)
    for k in range(5):   # shapes alternate: each is learnt once, none is confused with another
        a = ser(k, {"position": float("nan"), "velocity": 1.0 * k, "effort": None})
        b = ser(k, {"position": 2.0, "velocity": None, "effort": -1.0 * k})
        t, va = dec(a)
        assert t == k and math.isnan(va["position"]) and va["velocity"] == k and va["effort"] is None
        assert dec(b) == (k, {"position": 2.0, "velocity": None, "effort": -1.0 * k})


def test_decoder_variable_types_and_errors():
    s = cdr.serializer(cdr.STRING)(0, {"data": "hello"})
    assert cdr.decoder(cdr.STRING)(s) == (None, {"data": "hello"})
    d = cdr.serializer(cdr.DIAGNOSTIC_ARRAY)(5, {"status": [{"level": 2, "name": "n", "message": "m"}]})
    t, v = cdr.decoder(cdr.DIAGNOSTIC_ARRAY)(d)
    assert t == 5 and v["status"][0]["level"] == 2 and v["status"][0]["message"] == "m"
    with pytest.raises(BagError, match="no flat-value mapping"):
        cdr.decoder("std_msgs/msg/Float64")
    with pytest.raises(BagError, match="cannot decode"):
        cdr.decoder(cdr.VECTOR3_STAMPED)(b"\x00\x01\x00\x00\x01")

"""The JSON of sirius's messages: a sample's message is the JSON of its dict, and reads back."""

from __future__ import annotations

import json

from hypothesis import given
from hypothesis import strategies as st

from sirius_cli.messagejson import ENCODER, ENCODER_MESSAGES, Sample


@given(st.floats(allow_nan=False, allow_infinity=False), st.integers(-(2**63), 2**63 - 1),
       st.integers(-(2**63), 2**63 - 1), st.booleans())
def test_a_sample_is_the_json_of_its_dict_and_reads_back(t: float, right: int, left: int,
                                                         stop: bool) -> None:
    data = ENCODER.encode(Sample(t, right, left, stop))
    as_dict = {"t": t, "n_right": right, "n_left": left, "stop": stop}
    assert json.loads(data) == as_dict
    assert data == ENCODER.encode(as_dict)  # the same bytes, fields in the same order
    (back,) = ENCODER_MESSAGES.decode(b"[" + data + b"]")
    assert (back.t, back.n_right, back.n_left, back.stop) == (t, right, left, stop)

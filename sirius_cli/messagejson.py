"""The JSON of sirius's messages, by msgspec: the encoder every writer uses, and the
``/sirius/encoders`` message as the recording writer encodes it and as the reader of a
recording without its samples block decodes them all at once.

Its own module so that reading a recording from its block (``sirius check``) imports no
msgspec: :mod:`sirius_cli.logs` imports this where it writes, or reads per-sample messages.
"""

from __future__ import annotations

from typing import Final

import msgspec

ENCODER: Final = msgspec.json.Encoder()
"""Compact JSON; the callers check that floats are finite."""

DecodeError: Final = msgspec.DecodeError


class Sample(msgspec.Struct, gc=False):
    """A ``/sirius/encoders`` message (the fields of :data:`sirius_cli.logs.ENCODERS`): as
    the writer encodes it, the JSON of the dict ``{"t", "n_right", "n_left", "stop"}``,
    byte for byte (fields in that order), made faster than the dict (no cyclic GC); and as
    the reader of a recording without its block decodes them all at once."""

    t: float
    n_right: int
    n_left: int
    stop: bool


ENCODER_MESSAGES: Final = msgspec.json.Decoder(list[Sample])
"""Decodes the JSON array of many ``/sirius/encoders`` payloads in one call."""

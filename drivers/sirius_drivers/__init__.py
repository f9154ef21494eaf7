"""The bus-facing side of sirius: the chair's CAN frame layout and the simulated chair."""

from sirius_drivers.codec import ChairCodec, ChairStatus, default_dbc_path, wrap_int32

__all__ = ["ChairCodec", "ChairStatus", "default_dbc_path", "wrap_int32"]

"""Hypothesis strategies of random jaxwheel.ros2 messages, for tests/ros2."""

import dataclasses
import typing

import numpy as np
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
INTS = {"int8": (-2**7, 2**7 - 1), "uint8": (0, 2**8 - 1), "int32": (-2**31, 2**31 - 1),
        "uint32": (0, 2**32 - 1)}
DTYPES = {"int8": np.int8, "uint8": np.uint8, "int32": np.int32, "uint32": np.uint32,
          "float32": np.float32, "float64": np.float64}
BYTES_FIELDS = {("PointCloud2", "data"), ("OccupancyGrid", "data")}  # bytes in Python
# ROS strings: UTF-8 without NUL (both encoders NUL-terminate)
TEXT = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)),
               max_size=6)


def type_hints(cls) -> dict:
    return typing.get_type_hints(cls, include_extras=True)


def field_meta(annotation):
    """'float32' / sequence(...) / array(...) / a struct class / bool / str."""
    if typing.get_origin(annotation) is typing.Annotated:
        return typing.get_args(annotation)[1]
    return annotation


def _primitive(name: str) -> st.SearchStrategy:
    if name in INTS:
        return st.integers(*INTS[name])
    return st.floats(width=32 if name == "float32" else 64)  # NaN and +-inf included


def _strategy(meta) -> st.SearchStrategy:
    if isinstance(meta, str):
        return _primitive(meta)
    if meta is bool:
        return st.booleans()
    if meta is str:
        return TEXT
    if isinstance(meta, type) and dataclasses.is_dataclass(meta):
        return messages(meta)
    sub = _strategy(field_meta(meta.subtype))
    if hasattr(meta, "length"):  # array[T, n]
        return st.lists(sub, min_size=meta.length, max_size=meta.length)
    return st.lists(sub, max_size=3)


@st.composite
def messages(draw, cls):
    values = {}
    for name, annotation in type_hints(cls).items():
        if (cls.__name__, name) in BYTES_FIELDS:
            values[name] = draw(st.binary(max_size=24))
        else:
            values[name] = draw(_strategy(field_meta(annotation)))
    return cls(**values)

"""The type store: fuzzyseg_msgs as docs/formats.md defines them, and embedded schema text."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fuzzyseg_cli.errors import FuzzysegError
from fuzzyseg_cli.io.messages import (
    FUZZY_SEGMENT,
    FUZZY_SEGMENT_ARRAY,
    LOCALIZATION_STATE,
    msgdef_text,
    new,
    typestore,
    typestore_from_definitions,
)


def field_names(typename):
    return [name for name, _ in typestore().fielddefs[typename][1]]


def test_custom_types_have_the_contract_fields():
    assert field_names(FUZZY_SEGMENT) == ["rho", "theta", "t_rho", "t_theta", "start", "end", "k"]
    assert field_names(FUZZY_SEGMENT_ARRAY) == ["header", "segments"]
    assert field_names(LOCALIZATION_STATE) == [
        "header", "x", "y", "theta", "reliability", "converged", "box_x", "box_y", "box_theta"]


def test_schema_text_embeds_every_dependency():
    text = msgdef_text(FUZZY_SEGMENT_ARRAY)
    assert text.startswith("std_msgs/Header header\nfuzzyseg_msgs/FuzzySegment[] segments")
    for dep in ("std_msgs/Header", "builtin_interfaces/Time", "fuzzyseg_msgs/FuzzySegment",
                "geometry_msgs/Point"):
        assert f"MSG: {dep}\n" in text
    # A store with nothing but the embedded text decodes what the shared store encoded.
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, FUZZY_SEGMENT_ARRAY))
    seg = new(FUZZY_SEGMENT, rho=1.5, theta=0.25, t_rho=np.array([-0.1, -0.05, 0.05, 0.1]), k=7)
    msg = new(FUZZY_SEGMENT_ARRAY, segments=[seg])
    raw = typestore().serialize_cdr(msg, FUZZY_SEGMENT_ARRAY)
    back = store.deserialize_cdr(raw, FUZZY_SEGMENT_ARRAY)
    assert back.segments[0].k == 7 and back.segments[0].rho == 1.5
    np.testing.assert_array_equal(back.segments[0].t_rho, [-0.1, -0.05, 0.05, 0.1])


def test_unknown_type_is_a_clear_error():
    with pytest.raises(FuzzysegError, match="unknown message type"):
        msgdef_text("nosuch_msgs/msg/Thing")


def test_definitions_fall_back_to_humble_and_report_unknown_types():
    store, unknown = typestore_from_definitions(
        {"sensor_msgs/msg/LaserScan": "", "foo_msgs/msg/Bar": "not a definition ###"})
    assert "sensor_msgs/msg/LaserScan" in store.fielddefs
    assert unknown == ["foo_msgs/msg/Bar"]


def test_new_rejects_unknown_fields():
    with pytest.raises(TypeError, match="no fields"):
        new("geometry_msgs/msg/Point", w=1.0)


def test_static_definitions_are_the_type_store_texts():
    """io/msgdefs.py holds, for each type fuzzyseg writes, the text the type store makes."""
    from fuzzyseg_cli.io.msgdefs import MSGDEFS

    assert MSGDEFS
    for name, text in MSGDEFS.items():
        assert text == msgdef_text(name, static=False), name
        assert msgdef_text(name) == text


def test_definitions_store_is_built_once_per_set():
    defs = {"fuzzyseg_msgs/msg/LocalizationState": msgdef_text(LOCALIZATION_STATE)}
    a, unknown_a = typestore_from_definitions(defs)
    b, unknown_b = typestore_from_definitions(dict(defs))
    assert a is b and unknown_a == unknown_b == []
    unknown_a.append("x")  # the caller's list, not the cached one
    assert typestore_from_definitions(defs)[1] == []

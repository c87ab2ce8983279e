"""The method table: the protocol's methods, bound to handlers, documented with valid examples."""

from __future__ import annotations

import dataclasses

import pytest

from control_helpers import TABLES
from darwind.control import jsonrpc
from darwind.control.jsonrpc import Param
from darwind.control.methods import (CLIENT_TABLES, COMMANDS, EXTENSIBLE, MODES, SERVER_METHODS,
                                     build_methods, method_table)

# The core methods (walking, head, modes, posture, calibration, telemetry, the stop) and the
# choice of gait engine; the table has more (motion.*, ...).
CORE_METHODS = {"status", "walk.start", "walk.stop", "walk.set", "gait.preset", "mode.set",
                "head.set", "torque.set", "posture.set", "regulation.set",
                "calibration.reload", "telemetry.subscribe", "telemetry.unsubscribe", "estop",
                "gait.engine"}


def test_the_table_has_the_core_methods():
    assert CORE_METHODS <= {m.name for m in method_table(TABLES)}


def test_every_daemon_method_has_darwinctl_words_and_the_server_ones_none():
    names = {m.name for m in method_table(TABLES)}
    assert set(COMMANDS) == names - set(SERVER_METHODS)
    assert set(EXTENSIBLE) <= set(COMMANDS)


@pytest.mark.parametrize("method", method_table(TABLES), ids=lambda m: m.name)
def test_every_method_is_documented_and_its_example_is_valid(method):
    assert method.doc and method.doc[0].isupper()
    assert method.example.result is not None
    assert all(p.doc for p in method.params)
    method.validate(dict(method.example.params))  # raises if the example drifted from the schema


def test_walk_set_takes_the_cpg_params_by_name_with_their_ranges_and_none_required():
    walk = {m.name: m for m in method_table(TABLES)}["walk.set"]
    assert [p.name for p in walk.params] == ["compass", "turn", "lateral", "omega", "A_hip",
                                             "O_kPitch"]
    assert not any(p.required for p in walk.params)
    with pytest.raises(jsonrpc.RpcError, match="A_hip = 31 is out of range"):
        walk.validate({"A_hip": 31})


def test_a_required_cpg_param_is_made_optional_for_walk_set():
    tables = dataclasses.replace(TABLES, walk=(*TABLES.walk, Param("k", required=True,
                                                                     default=1.0)))
    walk = {m.name: m for m in method_table(tables)}["walk.set"]
    assert walk.validate({}) == {}


def test_mode_set_offers_the_four_modes():
    mode = {m.name: m for m in method_table(TABLES)}["mode.set"]
    assert mode.params[0].choices == MODES == ("idle", "walk", "ball_follow", "head_manual")


@pytest.mark.parametrize("change,problem", [
    ({"walk": (Param("compass"),)}, "Tables.walk lacks turn, lateral, omega"),
    ({"head": (Param("pan"),)}, "Tables.head lacks tilt"),
    ({"telemetry_fields": ("mode",)}, "lacks phase, compass"),
])
def test_tables_missing_what_the_protocol_names_are_refused(change, problem):
    with pytest.raises(ValueError, match=problem):
        method_table(dataclasses.replace(TABLES, **change))


def test_the_client_tables_build_a_table_too():
    assert {m.name for m in method_table(CLIENT_TABLES)} == {m.name for m in
                                                             method_table(TABLES)}


def test_build_methods_binds_every_daemon_method_and_no_other():
    handlers = {name: (lambda params, name=name: name) for name in COMMANDS}
    methods = {m.name: m for m in build_methods(TABLES, handlers)}
    assert methods["estop"].handler({}) == "estop"
    assert all(methods[name].handler is None for name in SERVER_METHODS)
    with pytest.raises(ValueError, match=r"missing \['estop'\]"):
        build_methods(TABLES, {k: v for k, v in handlers.items() if k != "estop"})
    with pytest.raises(ValueError, match=r"not daemon methods \['telemetry.subscribe'\]"):
        build_methods(TABLES, {**handlers, "telemetry.subscribe": handlers["estop"]})


def test_the_readme_section_covers_every_method():
    doc = jsonrpc.markdown(method_table(TABLES))
    methods = method_table(TABLES)
    for m in methods:
        assert f"### `{m.name}`" in doc
    assert doc.count("→ {") == doc.count("← {") == len(methods)

"""The parameter table: one declaration, validated sets, persistence, docs."""

import json
import math

import pytest

from fc.control import CONTROLLERS
from fc.params import BASE_PARAMS, ParamError, ParamStore, ParamType, build_specs
from sim.airframe import load_airframe


@pytest.fixture
def store():
    return ParamStore(build_specs(load_airframe("x500")))


def test_names_are_unique_and_fit_mavlink_16_chars(store):
    names = [s.name for s in store.specs]
    assert len(names) == len(set(names))
    assert all(0 < len(n) <= 16 for n in names)


def test_names_clients_use_are_declared(store):
    for name in ("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "RTL_RETURN_ALT", "MPC_XY_VEL_MAX",
                 "CTRL_TYPE", "MAV_SYS_ID", "FC_ATT_RATE", "FC_POS_RATE", "FC_NAV_RATE"):
        assert name in store


def test_every_controller_gain_is_a_parameter_with_the_airframe_default():
    thesis = load_airframe("thesis")
    store = ParamStore(build_specs(thesis))
    for entry in CONTROLLERS.values():
        prefix = {"quat": "QC_", "lqr": "LQR_"}[entry.name]
        for key, default, *_ in entry.factory.GAIN_SPECS:
            expected = thesis.controller.get(entry.name, {}).get(key, default)
            assert store[prefix + key.upper()] == pytest.approx(expected)
    # Table 1 of the thesis, through the airframe file
    assert (store["QC_KP_TRS"], store["QC_KD_TRS"], store["QC_KP_ROT"], store["QC_KD_ROT"]) == \
        (10.0, 2.0, 30.0, 5.0)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e9, -1.0, "abc", None])
def test_bad_values_are_refused_and_the_old_value_stays(store, value):
    old = store["MIS_TAKEOFF_ALT"]
    with pytest.raises(ParamError):
        store.set("MIS_TAKEOFF_ALT", value)
    assert store["MIS_TAKEOFF_ALT"] == old


def test_integer_parameters_refuse_fractions_and_keep_ints(store):
    with pytest.raises(ParamError, match="integer"):
        store.set("CTRL_TYPE", 0.5)
    assert store.set("CTRL_TYPE", 1.0) == 1 and isinstance(store["CTRL_TYPE"], int)


def test_unknown_name_is_refused(store):
    with pytest.raises(ParamError, match="unknown"):
        store.set("NO_SUCH_PARAM", 1)


def test_listeners_get_only_accepted_changes(store):
    seen = []
    store.subscribe(["MPC_XY_CRUISE"], lambda n, v: seen.append((n, v)))
    store.set("MPC_XY_CRUISE", 7.0)
    store.set("MPC_XY_CRUISE", 7.0)  # no change, no call
    with pytest.raises(ParamError):
        store.set("MPC_XY_CRUISE", 999)
    store.set("MIS_TAKEOFF_ALT", 5.0)  # not subscribed
    assert seen == [("MPC_XY_CRUISE", 7.0)]


def test_save_and_load_round_trip_only_changed_values(store, tmp_path):
    store.set("MIS_TAKEOFF_ALT", 12.5)
    store.set("CTRL_TYPE", 1)
    path = tmp_path / "params.json"
    store.save(path)
    assert json.loads(path.read_text())["params"] == {"CTRL_TYPE": 1, "MIS_TAKEOFF_ALT": 12.5}
    fresh = ParamStore(store.specs)
    assert fresh.load(path) == []
    assert fresh["MIS_TAKEOFF_ALT"] == 12.5 and fresh["CTRL_TYPE"] == 1


def test_load_skips_bad_entries_and_reports_them(store, tmp_path):
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"params": {"MIS_TAKEOFF_ALT": 1e6, "NOPE": 1,
                                           "MPC_XY_CRUISE": 6.0}}))
    problems = store.load(path)
    assert len(problems) == 2
    assert store["MPC_XY_CRUISE"] == 6.0
    assert store["MIS_TAKEOFF_ALT"] == store.spec("MIS_TAKEOFF_ALT").default


def test_docs_list_every_parameter(store):
    doc = store.to_markdown()
    for spec in store.specs:
        assert f"| {spec.name} |" in doc


def test_int_params_are_declared_int32():
    assert all(s.type in (ParamType.INT32, ParamType.REAL32) for s in BASE_PARAMS)
    assert {s.name for s in BASE_PARAMS if s.type is ParamType.INT32} >= {"CTRL_TYPE",
                                                                         "MAV_SYS_ID"}


def test_docs_parameters_md_is_generated_from_the_table():
    """docs/PARAMETERS.md is `python -m fc params-doc`; regenerate it when this fails."""
    from pathlib import Path

    doc = Path(__file__).resolve().parents[2] / "docs" / "PARAMETERS.md"
    assert doc.read_text() == ParamStore(build_specs(load_airframe("x500"))).to_markdown()


def test_values_view_is_live_and_read_only(store):
    """ParamStore.values (what hot paths index): every value as the table holds it,
    a set shows at once, and the view refuses writes (those go through set)."""
    assert dict(store.values) == dict(store.items())
    store.set("COM_OF_LOSS_T", 2.5)
    assert store.values["COM_OF_LOSS_T"] == store["COM_OF_LOSS_T"] == 2.5
    with pytest.raises(TypeError):
        store.values["COM_OF_LOSS_T"] = 3.0
    assert store["COM_OF_LOSS_T"] == 2.5

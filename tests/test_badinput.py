"""Bad input, generated: scenarios, data files, CLI calls and public API calls.

Each generated mistake must end in a ValueError whose message names the
field (the key path for scenarios, the file for data files) — never in an
exception from inside JAX or NumPy, never in a NaN result returned as valid.
Everything here stops in validation, before any simulation.
"""

import contextlib
import copy
import io
import json
import math
import string
import tempfile
from functools import lru_cache
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_io import small_run
import tomli_w
from test_scenario import SMALL

import vbijax as vb
from vbijax import _scenario_tables as tables
from vbijax import _sweep_plan
from vbijax._cli import main

SETTINGS = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------- scenario mutations
# Numeric keys of the SMALL scenario, with what is allowed: ("pos",) > 0, ("nonneg",) >= 0,
# ("range", lo, hi, lo_open, hi_open), ("int", lo, hi).
NUMERIC = {
    ("speed",): ("pos",), ("dt",): ("pos",), ("approach_length",): ("nonneg",),
    ("beam", "length"): ("pos",), ("beam", "E"): ("pos",), ("beam", "I"): ("pos",),
    ("beam", "mass_per_length"): ("pos",), ("beam", "damping_ratio"): ("range", 0.0, 1.0, False, True),
    ("beam", "n_elements"): ("int", 1, tables.MAX_ELEMENTS),
    ("beam", "damage", 0, "loss"): ("range", 0.0, 1.0, False, True),
    ("beam", "damage", 0, "start"): ("range", 0.0, 25.0, False, True),
    ("road", "seed"): ("int", 0, 2**32 - 1), ("road", "dx"): ("pos",),
    ("integrator", "alpha"): ("range", -0.5, 0.0, False, False),
    ("contact", "smoothing_length"): ("pos",), ("contact", "iterations"): ("int", 1, 100),
    ("outputs", "points", 0): ("range", 0.0, 25.0, False, False),
}
for _name, _value in SMALL["vehicle"].items():
    if _name != "type":
        NUMERIC[("vehicle", _name)] = ("nonneg",) if _name.endswith("_damping") else ("pos",)

ENUMS = {
    ("vehicle", "type"): tuple(tables.VEHICLE_PARAMETERS), ("road", "type"): tuple(tables.ROAD_KINDS),
    ("road", "class"): tuple("ABCDEFGHabcdefgh"), ("integrator", "type"): tuple(tables.INTEGRATOR_KINDS),
    ("contact", "type"): tuple(tables.CONTACT_KINDS), ("beam", "supports", 0, "type"): tuple(tables.SUPPORT_KINDS),
}
TABLES = {  # table path -> allowed keys
    (): tables.TOP_KEYS, ("beam",): tables.BEAM_KEYS,
    ("vehicle",): tuple(p[0] for p in tables.VEHICLE_PARAMETERS["half_car"]) + ("type",),
    ("road",): tables.ROAD_KINDS["iso8608"] + ("type",), ("integrator",): ("type", "alpha"),
    ("contact",): ("type", "smoothing_length", "iterations"), ("outputs",): tables.OUTPUT_KEYS,
    ("beam", "supports", 0): ("type", "position"), ("beam", "damage", 0): ("start", "end", "loss"),
}
REQUIRED = [("speed",), ("beam",), ("vehicle",), ("beam", "length"), ("beam", "E"), ("beam", "I"),
            ("beam", "mass_per_length"), ("beam", "n_elements"), ("road", "seed"), ("road", "type"),
            ("vehicle", "type"), ("beam", "supports", 0, "type"), ("beam", "supports", 0, "position"),
            ("beam", "damage", 0, "start"), ("beam", "damage", 0, "end"), ("beam", "damage", 0, "loss")] + \
    [("vehicle", n) for n, required, *_ in tables.VEHICLE_PARAMETERS["half_car"] if required]
CONTAINERS = [("beam",), ("vehicle",), ("road",), ("integrator",), ("contact",), ("outputs",),
              ("beam", "supports"), ("beam", "supports", 0), ("beam", "damage"), ("beam", "damage", 0),
              ("outputs", "points")]

TEXT = st.text(alphabet=string.ascii_letters + string.digits + " _-.()'", max_size=12)
NOT_NUMBERS = st.one_of(TEXT, st.booleans(), st.lists(st.floats(-1, 1), max_size=2),
                        st.dictionaries(st.sampled_from("abc"), st.integers(0, 3), max_size=2))
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def key_path(path) -> str:
    out = ""
    for part in path:
        out = f"{out}[{part}]" if isinstance(part, int) else (f"{out}.{part}" if out else part)
    return out


def bad_number(rule):
    kind = rule[0]
    if kind == "pos":
        wrong = st.one_of(st.floats(max_value=0.0, allow_nan=False), st.integers(-2**62, 0))
    elif kind == "nonneg":
        wrong = st.one_of(st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False),
                          st.integers(-2**62, -1))
    elif kind == "range":
        _, lo, hi, lo_open, hi_open = rule
        below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False)
        above = st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False)
        wrong = st.one_of(below, above)
    else:  # integers: out of range, or not an integer at all (a float, even 4.0)
        _, lo, hi = rule
        wrong = st.one_of(st.integers(-2**62, lo - 1), st.integers(hi + 1, 2**62),
                          st.floats(allow_nan=False, allow_infinity=False))
    return st.one_of(wrong, NON_FINITE, NOT_NUMBERS)


def set_at(data, path, value):
    target = data
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value


def del_at(data, path):
    target = data
    for part in path[:-1]:
        target = target[part]
    del target[path[-1]]


@st.composite
def bad_scenarios(draw):
    """(scenario dict, key path the error must name) for one generated mistake."""
    data = copy.deepcopy(SMALL)
    kind = draw(st.sampled_from(["number", "number", "number", "enum", "unknown", "missing", "container"]))
    if kind == "number":
        path = draw(st.sampled_from(sorted(NUMERIC, key=str)))
        value = draw(bad_number(NUMERIC[path]))
        set_at(data, path, value)
        return data, key_path(path)
    if kind == "enum":
        path = draw(st.sampled_from(sorted(ENUMS, key=str)))
        value = draw(st.one_of(TEXT.filter(lambda s: s not in ENUMS[path]), st.integers(), st.booleans()))
        set_at(data, path, value)
        return data, key_path(path)
    if kind == "unknown":
        table = draw(st.sampled_from(sorted(TABLES, key=str)))
        allowed = TABLES[table]
        base = draw(st.sampled_from(allowed))
        # A typo of an allowed key (a dropped, doubled or swapped letter) or a new word.
        typo = st.one_of(
            st.integers(0, max(len(base) - 1, 0)).map(lambda i: base[:i] + base[i + 1:]),
            st.integers(0, max(len(base) - 1, 0)).map(lambda i: base[:i] + base[i] + base[i:]),
            st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True),
        )
        key = draw(typo.filter(lambda k: k and k not in allowed))
        target = data
        for part in table:
            target = target[part]
        target[key] = draw(st.one_of(st.floats(allow_nan=False), TEXT))
        return data, key_path(table + (key,))
    if kind == "missing":
        path = draw(st.sampled_from(REQUIRED))
        del_at(data, path)
        return data, key_path(path)
    path = draw(st.sampled_from(CONTAINERS))
    # Not the wrong kinds that are right: one number is a valid outputs.points, an array a valid vehicle list.
    scalars = st.one_of(TEXT, st.booleans()) if path == ("outputs", "points") else \
        st.one_of(st.floats(allow_nan=False), TEXT, st.booleans())
    is_array = path[-1] in ("supports", "damage", "points") or path == ("vehicle",)
    value = draw(scalars if is_array else st.one_of(scalars, st.lists(st.integers(), max_size=2)))
    set_at(data, path, value)
    return data, key_path(path)


@settings(max_examples=250, **SETTINGS)
@given(bad_scenarios())
def test_bad_scenarios_name_the_key(case):
    data, key = case
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_scenario(data)
    exc = info.value
    assert exc.key == key, (str(exc), key)
    assert str(exc).startswith(f"{key}: ") and "\n" not in str(exc)


@settings(max_examples=60, **SETTINGS)
@given(bad_scenarios())
def test_bad_scenario_files_through_the_cli(case):
    data, key = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_text(tomli_w.dumps(data))
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["simulate", str(path), "-o", str(Path(tmp) / "out.npz")])
        assert rc == 2
        lines = err.getvalue().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"vbijax simulate: error: {path}: {key}: "), lines
        assert not (Path(tmp) / "out.npz").exists()


# --------------------------------------------------------------------------- profile data files
GOOD_ROWS = [(-10.0 + 2.0 * i, 1e-3 * math.sin(i)) for i in range(30)]


@st.composite
def bad_profiles(draw):
    """Bytes of a bad road profile file and a fragment the error must contain."""
    rows = [list(r) for r in GOOD_ROWS]
    kind = draw(st.sampled_from(["cell", "columns", "order", "nonfinite", "short", "binary"]))
    i = draw(st.integers(1, len(rows) - 1))
    if kind == "cell":
        rows[i][draw(st.integers(0, 1))] = draw(TEXT.filter(lambda s: _not_float(s) and "#" not in s and "," not in s
                                                            and s.strip() != ""))
        return _csv(rows), f"line {i + 1}: expected 2 numbers"
    if kind == "columns":
        rows[i] = rows[i] + [draw(st.floats(allow_nan=False))] * draw(st.integers(1, 3))
        return _csv(rows), f"line {i + 1}: expected 2 numbers"
    if kind == "order":
        rows[i][0] = rows[i - 1][0] - draw(st.floats(0.0, 100.0))
        return _csv(rows), "x must be strictly increasing"
    if kind == "nonfinite":
        col = draw(st.integers(0, 1))
        rows[i][col] = draw(NON_FINITE)
        return _csv(rows), f"{'x' if col == 0 else 'elevation'} must be finite"
    if kind == "short":
        return _csv(rows[:draw(st.integers(0, 1))]), "needs at least 2 stations"
    return b"\xff\xfe" + draw(st.binary(max_size=20)), "not a UTF-8 text file"


def _not_float(s):
    try:
        float(s)
    except ValueError:
        return True
    return False


def _csv(rows):
    return "".join(",".join(repr(float(v)) if not isinstance(v, str) else v for v in r) + "\n" for r in rows).encode()


@settings(max_examples=80, **SETTINGS)
@given(bad_profiles())
def test_bad_profile_files_name_the_file(case):
    content, fragment = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "road.csv"
        path.write_bytes(content)
        with pytest.raises(vb.ScenarioError) as info:
            vb.read_profile(str(path), key="road.file")
    msg = str(info.value)
    assert msg.startswith(f"road.file: {path}") and fragment in msg, (msg, fragment)


# --------------------------------------------------------------------------- result data files
@lru_cache(maxsize=1)
def _saved_entries():
    scenario, result = small_run()
    with tempfile.TemporaryDirectory() as tmp:
        path = vb.save_result(Path(tmp) / "r.npz", result, scenario)
        with np.load(path) as z:
            return {k: z[k] for k in z.files}


@st.composite
def bad_results(draw):
    """(entries of a broken result NPZ, fragment the error must contain)."""
    entries = dict(_saved_entries())
    meta = json.loads(str(entries["metadata"]))
    names = [n for n in sorted(entries) if n not in ("metadata",) and not n.endswith("_points") and n != "points"]
    kind = draw(st.sampled_from(["drop", "dtype", "shape", "nonfinite", "meta", "metajson"]))
    name = draw(st.sampled_from(names))
    if kind == "drop":
        del entries[name]
        return entries, f"{name}: missing array"
    if kind == "dtype":
        dtype = draw(st.sampled_from([np.float32, np.int64, np.complex128, np.bool_]))
        entries[name] = entries[name].astype(dtype)
        return entries, f"{name}: must be float64 (the file's precision), got {np.dtype(dtype)}"
    if kind == "shape":
        a = entries[name]
        entries[name] = np.zeros(tuple(s + draw(st.integers(1, 3)) for s in a.shape) or (2,))
        # t, static_load and modal_stiffness set the sizes the others are checked against.
        return entries, "expected shape"
    if kind == "nonfinite":
        a = entries[name].copy()
        a.flat[draw(st.integers(0, a.size - 1))] = draw(NON_FINITE)
        entries[name] = a
        return entries, f"{name}: holds non-finite values"
    if kind == "meta":
        field, value = draw(st.sampled_from([
            ("format", "other"), ("format_version", 0), ("format_version", 99), ("format_version", "1"),
            ("n_elements", 0), ("n_elements", 4.5), ("n_elements", None), ("dof_names", "bounce"),
            ("dof_names", [1, 2, 3, 4])]))
        meta[field] = value
        entries["metadata"] = np.array(json.dumps(meta))
        return entries, f"metadata.{field}"
    entries["metadata"] = draw(st.sampled_from([np.array("{"), np.array("[1, 2]"), np.arange(3.0)]))
    return entries, "metadata: not a JSON object"


@pytest.mark.slow
@settings(max_examples=80, **SETTINGS)
@given(bad_results())
def test_bad_result_files_are_refused(case):
    entries, fragment = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bad.npz"
        np.savez(path, **entries)
        with pytest.raises(vb.ResultFileError) as info:
            vb.load_result(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and fragment in msg, (msg, fragment)


# --------------------------------------------------------------------------- the public API
_BEAM = dict(length=25.0, E=2.75e10, I=0.12, mass_per_length=4800.0, n_elements=4)
_HALF = {k: v for k, v in SMALL["vehicle"].items() if k != "type"}


def _api_calls():
    beam = vb.Beam.uniform(**_BEAM)
    car = vb.SprungMass(1200.0, 5e5)
    key = jax.random.PRNGKey(0)
    calls = [(f, ("pos",), "Beam " + f, lambda v, f=f: vb.Beam.uniform(**{**_BEAM, f: v}))
             for f in ("length", "E", "I", "mass_per_length")]
    calls.append(("damping_ratio", ("range", 0.0, 1.0, False, True), "Beam damping_ratio",
                  lambda v: vb.Beam.uniform(**_BEAM, damping_ratio=v)))
    calls += [(f"HalfCar.{f}", ("nonneg",) if f.endswith("_damping") else ("pos",), "HalfCar " + f,
               lambda v, f=f: vb.HalfCar(**{**_HALF, f: v})) for f in _HALF]
    calls += [(f"QuarterCar.{f}", ("pos",), "QuarterCar " + f,
               lambda v, f=f: vb.QuarterCar(**{**dict(body_mass=1.0, axle_mass=1.0, suspension_stiffness=1.0,
                                                       tyre_stiffness=1.0), f: v}))
              for f in ("body_mass", "axle_mass", "suspension_stiffness", "tyre_stiffness")]
    calls += [(f, ("pos",), "simulate " + f,
               lambda v, f=f: vb.simulate(beam, car, **{"speed": 10.0, "dt": 0.01, f: v}))
              for f in ("speed", "dt", "duration", "gravity")]
    calls.append(("approach_length", ("nonneg",), "simulate approach_length",
                  lambda v: vb.simulate(beam, car, speed=10.0, dt=0.01, approach_length=v)))
    calls += [(f, ("pos",), "iso8608 " + f, lambda v, f=f: vb.iso8608(key, "A", **{"length": 10.0, f: v}))
              for f in ("length", "dx", "gd", "n0", "waviness", "dn")]
    calls.append(("HHT.alpha", ("range", -0.5, 0.0, False, False), "HHT alpha", lambda v: vb.HHT(alpha=v)))
    calls.append(("SmoothContact.smoothing_length", ("pos",), "SmoothContact",
                  lambda v: vb.SmoothContact(smoothing_length=v)))
    calls.append(("loss", ("range", 0.0, 1.0, False, True), "zone_factors loss",
                  lambda v: vb.zone_factors(beam, 5.0, 10.0, v)))
    return calls


API_CALLS = _api_calls()
NUMERIC_BAD = {
    "pos": st.one_of(st.floats(max_value=0.0, allow_nan=False), NON_FINITE),
    "nonneg": st.one_of(st.floats(max_value=-1e-300, allow_nan=False), NON_FINITE),
}


@st.composite
def bad_api_calls(draw):
    field, rule, label, call = draw(st.sampled_from(API_CALLS))
    if rule[0] == "range":
        _, lo, hi, lo_open, hi_open = rule
        value = draw(st.one_of(st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False),
                               st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False), NON_FINITE))
    else:
        value = draw(NUMERIC_BAD[rule[0]])
    return field, label, call, value


@settings(max_examples=80, **SETTINGS)
@given(bad_api_calls())
def test_bad_numbers_in_the_public_api_name_the_field(case):
    field, label, call, value = case
    with pytest.raises(ValueError) as info:
        call(value)
    assert f"{field}:" in str(info.value), (label, value, info.value)


# --------------------------------------------------------------------------- sweep tables
SWEEP_BASE = {"locations": [6.25, 12.5], "severities": [0.2], "zone_length": 6.25, "speeds": [10.0],
              "chunk_size": 4}
SWEEP_NUMERIC = {("sweep", "locations", 0): ("range", 0.0, 25.0, False, False),
                 ("sweep", "severities", 0): ("range", 0.0, 1.0, True, True),
                 ("sweep", "zone_length"): ("pos",), ("sweep", "speeds", 0): ("pos",),
                 ("sweep", "chunk_size"): ("int", 1, _sweep_plan.MAX_SWEEP_SCENARIOS),
                 ("sweep", "road_seeds", 0): ("int", 0, 2**32 - 1)}


@st.composite
def bad_sweeps(draw):
    data = copy.deepcopy(SMALL)
    data["sweep"] = copy.deepcopy(SWEEP_BASE) | {"road_seeds": [1, 2]}
    kind = draw(st.sampled_from(["number", "number", "channel", "unknown"]))
    if kind == "number":
        path = draw(st.sampled_from(sorted(SWEEP_NUMERIC, key=str)))
        set_at(data, path, draw(bad_number(SWEEP_NUMERIC[path])))
        return data, key_path(path)
    if kind == "channel":
        from vbijax._saveat import CHANNELS

        data["sweep"]["outputs"] = [draw(st.one_of(TEXT.filter(lambda s: s not in CHANNELS), st.integers()))]
        return data, "sweep.outputs[0]"
    key = draw(st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True).filter(lambda k: k not in _sweep_plan.SWEEP_KEYS))
    data["sweep"][key] = 1
    return data, f"sweep.{key}"


@pytest.mark.slow
@settings(max_examples=20, **SETTINGS)  # each one parses the base scenario (JAX objects): keep it short
@given(bad_sweeps())
def test_bad_sweep_tables_name_the_key(case):
    data, key = case
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_sweep(data)
    assert info.value.key == key and str(info.value).startswith(f"{key}: "), (str(info.value), key)

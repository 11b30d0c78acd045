"""Result files: every output array of a run in an NPZ, with JSON metadata; CSV export.

An NPZ written by ``save_result`` holds each array field of
``vbijax.Result`` under its own name (float64, bit for bit), the
bridge response at the output points (``points`` (n_p,) m and
``bridge_displacement_at_points`` / ``_velocity_`` / ``_acceleration_``
(n_t, n_p)), and ``metadata``: a JSON text with the format tag, the full
normalised scenario (when there is one), the vbijax, JAX and NumPy versions
and the precision (``float64``, or ``float32`` for a run with
``dtype=float32``: every array then has that dtype). ``load_result`` reads it back exactly, with
``np.load(..., allow_pickle=False)``: a file holding Python objects is
refused, never unpickled.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

FORMAT = "vbijax.result"
FORMAT_VERSION = 1
#: ``formats`` of ``_open`` that accepts any tag (to tell files apart), with any version up to this.
ANY_FORMAT = object()
FORMAT_VERSION_LIMIT = 2**31
#: Result fields that are not arrays (kept in the metadata).
_STATIC = ("n_elements", "dof_names")
POINT_ARRAYS = ("points", "bridge_displacement_at_points", "bridge_velocity_at_points",
                "bridge_acceleration_at_points")
#: Result arrays present only in some runs (the static correction's, the section forces), saved when present.
OPTIONAL_ARRAYS = ("residual_flexibility", "sections", "bending_moment", "shear_force")


class ResultFileError(ValueError):
    """A result file that cannot be read back: the message names the file and the problem."""


def _array_fields() -> tuple[str, ...]:
    from ._simulate import Result

    return tuple(f.name for f in dataclasses.fields(Result) if f.name not in _STATIC + POINT_ARRAYS + OPTIONAL_ARRAYS)


def _versions() -> dict:
    import jax

    from . import __version__

    return {"vbijax": __version__, "jax": jax.__version__, "numpy": np.__version__}


def _check_output_path(path: Path, suffix: str) -> Path:
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise ValueError(f"{path}: the output file name must end in {suffix}")
    if path.is_dir():
        raise ValueError(f"{path}: is a directory")
    return path


def _write_npz(path: Path, meta: dict, arrays: dict) -> Path:
    """Write ``arrays`` and the JSON ``meta`` atomically to the NPZ ``path``."""
    try:
        text = json.dumps(meta, allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata: must be JSON-serialisable without NaN/inf ({exc})") from None
    # A 0-d unicode array: stored as plain bytes and read back without pickle.
    _atomic_write(path, lambda fh: np.savez(fh, metadata=np.array(text), **arrays))
    return path


def _atomic_write(path: Path, write) -> None:
    """Write through a temporary file in the same folder, then rename: a failed write leaves no partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            # On disk before the rename: a store resumed after a crash trusts every file it finds.
            os.fsync(fh.fileno())
        # mkstemp creates the file private (0600); give it the permissions of a plain open().
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def deck_points(result, points) -> np.ndarray:
    """(n_p, 2) (x, y) points (m) of a deck result: the run's own by default, else some of them."""
    own = np.zeros((0, 2)) if result.points is None else np.asarray(result.points, float).reshape(-1, 2)
    if points is None:
        return own
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points: a deck result's points are (x, y) pairs (m), got shape {pts.shape}")
    result.bridge_displacement(pts)  # each must be one the run computed (the error names them)
    return pts


def _points(result, scenario, points) -> np.ndarray:
    if result.n_elements == 0:
        return deck_points(result, points)
    if points is None and scenario is not None:
        points = scenario.points
    elif points is None:
        own = result.points is not None and np.asarray(result.points).size
        points = np.asarray(result.points) if own else [0.5 * float(np.asarray(result.length))]
    pts = np.atleast_1d(np.asarray(points, dtype=float))
    L = float(np.asarray(result.length))
    if pts.ndim != 1 or pts.size == 0 or not np.all(np.isfinite(pts)) or np.any(pts < 0) or np.any(pts > L):
        raise ValueError(f"points: must be bridge positions in [0, {L:g}] m, got {np.asarray(points).tolist()!r}")
    return pts


def save_result(path, result, scenario=None, *, points=None, metadata: dict | None = None) -> Path:
    """Write ``result`` (a ``vbijax.Result``) to ``path`` (``.npz``).

    ``scenario``: the ``vbijax.Scenario`` it came from (stored in full
    in the metadata; its output points are used). ``points``: bridge
    positions (m) whose displacement, velocity and acceleration histories are
    stored as well (default: the scenario's, else midspan; on a deck, (n, 2)
    (x, y) points among those its run computed, default all of them). ``metadata``:
    extra JSON-serialisable entries under ``"user"``. Returns the path.
    """
    from ._simulate import Result

    if not isinstance(result, Result):
        raise ValueError(f"result: must be a vb.Result, got {type(result).__name__}")
    path = _check_output_path(path, ".npz")
    arrays = {name: np.asarray(getattr(result, name)) for name in _array_fields()}
    dtypes = {str(a.dtype) for a in arrays.values()}
    if dtypes not in ({"float64"}, {"float32"}):
        raise ValueError(f"result: arrays must all be float64 or all float32, got {sorted(dtypes)}")
    arrays.update({name: np.asarray(getattr(result, name)) for name in OPTIONAL_ARRAYS
                   if getattr(result, name) is not None})
    pts = _points(result, scenario, points)
    arrays["points"] = pts
    own = None if result.points is None else np.asarray(result.points)
    if own is not None and own.size == pts.size and own.size and np.array_equal(own.reshape(pts.shape), pts):
        # The result's own histories at these points (computed in the time loop), bit for bit.
        arrays.update({name: np.asarray(getattr(result, name)) for name in POINT_ARRAYS[1:]})
    elif pts.size == 0:  # a deck run without bridge points
        arrays.update({name: np.zeros((arrays["t"].shape[0], 0), arrays["t"].dtype) for name in POINT_ARRAYS[1:]})
    else:
        arrays["bridge_displacement_at_points"] = np.asarray(result.bridge_displacement(pts))
        arrays["bridge_velocity_at_points"] = np.asarray(result.bridge_velocity(pts))
        arrays["bridge_acceleration_at_points"] = np.asarray(result.bridge_acceleration(pts))
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "versions": _versions(),
        "precision": str(arrays["t"].dtype),
        "n_elements": int(result.n_elements),
        # A deck's DOFs are not 2(n_elements + 1): its mode shapes' rows, for the reader's shape checks.
        "n_dof": int(np.shape(result.mode_shapes)[0]),
        "dof_names": list(result.dof_names),
        "arrays": sorted(arrays),
        "scenario": None if scenario is None else scenario.config,
        "scenario_source": None if scenario is None else scenario.source,
        "inputs": {} if scenario is None else scenario.inputs,
        "user": metadata or {},
    }
    return _write_npz(path, meta, arrays)


def _metadata(path: Path, npz, formats) -> dict:
    """The checked JSON metadata entry of an open NPZ file."""
    try:
        meta_arr = npz["metadata"]
    except KeyError:
        raise ResultFileError(f"{path}: not a vbijax result file (no 'metadata' entry)") from None
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultFileError(f"{path}: metadata: unreadable ({exc})") from None
    try:
        if meta_arr.dtype.kind != "U" or meta_arr.ndim != 0:
            raise ValueError("not a text entry")
        meta = json.loads(str(meta_arr))
        if not isinstance(meta, dict):
            raise ValueError("not a JSON object")
    except ValueError as exc:
        raise ResultFileError(f"{path}: metadata: not a JSON object ({exc})") from None
    if formats is ANY_FORMAT:
        formats = {meta["format"]: FORMAT_VERSION_LIMIT} if isinstance(meta.get("format"), str) else {}
    if meta.get("format") not in formats:
        want = " or ".join(repr(f) for f in formats) or "a format tag (text)"
        raise ResultFileError(f"{path}: metadata.format: expected {want}, got {meta.get('format')!r}")
    newest = formats[meta["format"]]
    version = meta.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= newest:
        raise ResultFileError(f"{path}: metadata.format_version: this version reads 1 to {newest} of "
                              f"{meta['format']!r}, got {version!r}")
    return meta


def _open(path, formats=None) -> tuple[Path, dict, zipfile.ZipFile]:
    """Open a vbijax NPZ archive; ``formats`` maps each accepted format tag to its newest version."""
    formats = {FORMAT: FORMAT_VERSION} if formats is None else formats
    path = Path(path)
    if not path.exists():
        raise ResultFileError(f"{path}: no such file")
    if path.is_dir():
        raise ResultFileError(f"{path}: is a directory, not a result file")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    # Anything but a zip archive is refused before np.load sees it (np.load would try pickle on it).
    if magic != b"PK\x03\x04":
        raise ResultFileError(f"{path}: not a vbijax result file (not an NPZ archive)")
    try:
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultFileError(f"{path}: not a vbijax result file (cannot read it as NPZ: {exc})") from None
    try:
        meta = _metadata(path, npz, formats)
    except BaseException:
        npz.close()
        raise
    return path, meta, npz


def load_metadata(path) -> dict:
    """The JSON metadata of a result file: scenario, versions, precision, ..."""
    _, meta, npz = _open(path)
    npz.close()
    return meta


def _read(path, npz, name, dtype=np.float64) -> np.ndarray:
    if name not in npz.files:
        raise ResultFileError(f"{path}: {name}: missing array")
    try:
        a = npz[name]
    except ValueError as exc:  # object arrays need pickle, which stays off
        raise ResultFileError(f"{path}: {name}: refused ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultFileError(f"{path}: {name}: unreadable ({exc})") from None
    if a.dtype != dtype:
        raise ResultFileError(f"{path}: {name}: must be {np.dtype(dtype)} (the file's precision), got {a.dtype}")
    if not np.all(np.isfinite(a)):
        raise ResultFileError(f"{path}: {name}: holds non-finite values (NaN or inf); the run diverged")
    return a


def _shapes(meta, arrays) -> dict:
    """Expected shape of every array, from the sizes the file itself declares."""
    n_t = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1
    n_a = arrays["static_load"].shape[0] if arrays["static_load"].ndim == 1 else -1
    n_m = arrays["modal_stiffness"].shape[0] if arrays["modal_stiffness"].ndim == 1 else -1
    n_v = len(meta["dof_names"])
    n_dof = meta["n_dof"] if meta["n_elements"] == 0 else 2 * (meta["n_elements"] + 1)
    shapes = {"t": (n_t,), "length": (), "static_load": (n_a,), "modal_stiffness": (n_m,),
              "mode_shapes": (n_dof, n_m), "contact_residual": (n_t,)}
    if "residual_flexibility" in arrays:
        shapes["residual_flexibility"] = (n_dof, n_dof)
    if "sections" in arrays:
        n_s = arrays["sections"].shape[0] if arrays["sections"].ndim in (1, 2) else -1
        shapes["sections"] = (n_s, 2) if meta["n_elements"] == 0 else (n_s,)  # a grillage's (x, y) stations
        shapes.update({name: (n_t, n_s) for name in ("bending_moment", "shear_force") if name in arrays})
    for name in ("axle_position", "contact_force", "contact_displacement", "road_elevation"):
        shapes[name] = (n_t, n_a)
    for name in ("vehicle_displacement", "vehicle_velocity", "vehicle_acceleration"):
        shapes[name] = (n_t, n_v)
    for name in ("modal_displacement", "modal_velocity", "modal_acceleration"):
        shapes[name] = (n_t, n_m)
    return shapes


def load_result(path):
    """Read a result file written by ``save_result``: the ``vbijax.Result``, exactly.

    A deck's file (``n_elements`` 0, its DOF count in the metadata) comes
    back with its (x, y) ``points``, where its bridge response is read.
    The arrays come back as NumPy float64 arrays, bit for bit those saved;
    the result's methods (``bridge_acceleration(x)``, ``lift_off``, ...) work
    on them. Raises ``ResultFileError`` (a ``ValueError``) naming the
    file and the problem: not an NPZ, pickled objects, a missing or
    mis-shaped array, non-finite values, an unknown format version.
    """
    from ._simulate import Result

    path, meta, npz = _open(path)
    with npz:
        n_el, names = meta.get("n_elements"), meta.get("dof_names")
        if not isinstance(n_el, int) or isinstance(n_el, bool) or n_el < 0:
            raise ResultFileError(f"{path}: metadata.n_elements: must be an integer >= 0 (0 for a deck), "
                                  f"got {n_el!r}")
        n_dof = meta.get("n_dof")
        if n_el == 0 and (not isinstance(n_dof, int) or isinstance(n_dof, bool) or n_dof < 1):
            raise ResultFileError(f"{path}: metadata.n_dof: a deck result needs its number of DOFs, an "
                                  f"integer >= 1, got {n_dof!r}")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ResultFileError(f"{path}: metadata.dof_names: must be a list of strings, got {names!r}")
        precision = meta.get("precision")
        if precision not in ("float64", "float32"):
            raise ResultFileError(f"{path}: metadata.precision: must be 'float64' or 'float32', got {precision!r}")
        arrays = {name: _read(path, npz, name, np.dtype(precision)) for name in _array_fields()}
        arrays.update({name: _read(path, npz, name, np.dtype(precision)) for name in OPTIONAL_ARRAYS
                       if name in npz.files})
    for name, shape in _shapes(meta, arrays).items():
        if arrays[name].shape != shape or -1 in shape:
            raise ResultFileError(f"{path}: {name}: expected shape {shape} from the other arrays and the "
                                  f"metadata, got {arrays[name].shape}")
    if arrays["t"].size < 2 or not np.all(np.diff(arrays["t"]) > 0):
        raise ResultFileError(f"{path}: t: must hold at least 2 increasing times")
    if not arrays["length"] > 0:
        raise ResultFileError(f"{path}: length: must be > 0, got {float(arrays['length']):g}")
    points = load_points(path)
    if n_el == 0 and (points["points"].ndim != 2 or points["points"].shape[1:] != (2,)):
        raise ResultFileError(f"{path}: metadata.n_elements: 0 marks a deck result, whose points are (x, y) "
                              f"pairs (m) of shape (n_p, 2); the file's points have shape {points['points'].shape}")
    return Result(**arrays, **points, n_elements=n_el, dof_names=tuple(names))


def load_points(path) -> dict:
    """The bridge histories at the output points of a result file: ``points`` (n_p,) m and
    ``bridge_{displacement,velocity,acceleration}_at_points`` (n_t, n_p)."""
    path, meta, npz = _open(path)
    with npz:
        points = _read(path, npz, "points")
        return {"points": points, **{name: _read(path, npz, name, np.dtype(meta.get("precision", "float64")))
                                     for name in POINT_ARRAYS[1:]}}


def _unit(dof: str, kind: int) -> str:
    """SI unit of a vehicle DOF's displacement/velocity/acceleration (kind 0/1/2)."""
    base = "rad" if dof in ("pitch", "roll") else "m" if dof in (
        "body", "axle", "bounce", "front_axle", "rear_axle", "front_left_axle", "front_right_axle", "rear_left_axle",
        "rear_right_axle") else "m or rad"
    return base + ("", "/s", "/s^2")[kind]


def csv_columns(result, points) -> tuple[list[str], np.ndarray]:
    """Header names (with units) and the (n_t, n_columns) table that ``export_csv`` writes."""
    pts = np.asarray(points, float)
    pts = pts.reshape(-1, 2) if result.n_elements == 0 else np.atleast_1d(pts)
    cols, data = ["t [s]"], [np.asarray(result.t)]
    n_a = np.asarray(result.contact_force).shape[1]
    lift = np.asarray(result.lift_off)
    for j in range(n_a):
        a = f"axle{j + 1}"
        for label, arr in ((f"{a}_position [m]", result.axle_position),
                           (f"{a}_contact_force [N]", result.contact_force),
                           (f"{a}_contact_displacement [m]", result.contact_displacement),
                           (f"{a}_road_elevation [m]", result.road_elevation)):
            cols.append(label)
            data.append(np.asarray(arr)[:, j])
        cols.append(f"{a}_lift_off [0/1]")
        data.append(lift[:, j].astype(float))
    names = list(result.dof_names)
    for i, name in enumerate(names):
        label = name if names.count(name) == 1 else f"{name}{i + 1}"
        for kind, (what, arr) in enumerate((("displacement", result.vehicle_displacement),
                                            ("velocity", result.vehicle_velocity),
                                            ("acceleration", result.vehicle_acceleration))):
            cols.append(f"{label}_{what} [{_unit(name, kind)}]")
            data.append(np.asarray(arr)[:, i])
    for what, fn, unit in (("displacement", result.bridge_displacement, "m"),
                           ("velocity", result.bridge_velocity, "m/s"),
                           ("acceleration", result.bridge_acceleration, "m/s^2")):
        values = np.asarray(fn(pts)) if len(pts) else np.zeros((np.shape(result.t)[0], 0))
        for k, x in enumerate(pts):
            # A deck's (x, y) point without a comma, which would split the column.
            at = f"x{x[0]:g}m_y{x[1]:g}m" if np.ndim(x) else f"{x:g}m"
            cols.append(f"bridge_{what}@{at} [{unit}]")
            data.append(values[:, k])
    return cols, np.column_stack(data)


def export_csv(path, result, points=None) -> Path:
    """Write the time histories of ``result`` as CSV for spreadsheets; returns the path.

    One row per time step; columns: ``t [s]``; per axle position, contact
    force, contact displacement, road elevation and a 0/1 lift-off flag; per
    vehicle DOF displacement, velocity and acceleration; bridge displacement,
    velocity and acceleration at ``points`` (m, default midspan; on a deck
    the run's own (x, y) points, columns ``@x…m_y…m``). Numbers are
    written with 17 significant digits, so they read back exactly.
    """
    path = _check_output_path(path, ".csv")
    pts = _points(result, None, points)
    cols, table = csv_columns(result, pts)

    def write(fh):
        fh.write((",".join(cols) + "\n").encode("ascii"))
        np.savetxt(fh, table, delimiter=",", fmt="%.17g")

    _atomic_write(path, write)
    return path


# --------------------------------------------------------------------------- the container, for other packages
def save_archive(path, format: str, arrays: dict, metadata: dict, *, format_version: int = 1) -> Path:
    """Write ``arrays`` and JSON ``metadata`` atomically to the NPZ file ``path`` (``.npz``).

    The container of vbijax's files, public for packages built on vbijax
    (``inverse`` writes its identification files with it). ``format`` is the
    file's tag (e.g. ``"vbijax.result"``) and ``format_version`` its version;
    both, the creation time and the vbijax, JAX and NumPy versions are added
    to ``metadata``, which must be JSON-serialisable without NaN or inf.
    ``arrays``: name → NumPy array (no object arrays: files are read without
    pickle). Returns the path.
    """
    path = _check_output_path(path, ".npz")
    meta = {"format": format, "format_version": int(format_version),
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": _versions(), **metadata}
    return _write_npz(path, meta, arrays)


def load_archive(path, formats: dict) -> tuple[dict, dict]:
    """Read an NPZ file written by ``save_archive``: ``(metadata, arrays)``.

    ``formats`` maps each accepted format tag to the newest version the
    caller reads; another tag or a newer version is refused. Every array is
    read without pickle and must be float64 and finite. Raises
    ``ResultFileError`` naming the file and the problem.
    """
    path, meta, npz = _open(path, formats=dict(formats))
    with npz:
        arrays = {name: _read(path, npz, name) for name in npz.files if name != "metadata"}
    return meta, arrays


def archive_format(path) -> str:
    """The ``format`` tag of a vbijax NPZ file (e.g. ``"vbijax.result"``), read from its metadata."""
    path = Path(path)
    _, meta, npz = _open(path, formats=ANY_FORMAT)
    npz.close()
    return meta["format"]

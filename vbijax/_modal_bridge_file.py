"""Modal bridge files: deck modes exported from an FE code, read into a ``ModalBridge``.

NPZ (read without pickle): arrays ``nodes`` (n_nodes, 2) in m, ``shapes``
(n_nodes, n_modes) mass-normalised, ``frequencies`` (n_modes,) in Hz, and
optionally ``damping_ratios`` (n_modes,) or (), ``slopes_x`` and ``slopes_y``
(n_nodes, n_modes), ``mass_matrix`` (n_nodes, n_nodes).

CSV: two files. The shapes file has a header line and one row per node:
``x, y, φ_1, …, φ_n``. The modes file (``modes=``) has a header line and
one row per mode: ``frequency_hz, damping_ratio``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ._modal_bridge import ModalBridge

_NPZ_REQUIRED = ("nodes", "shapes", "frequencies")
_NPZ_OPTIONAL = ("damping_ratios", "slopes_x", "slopes_y", "mass_matrix")


def read_modal_bridge(path: str | Path, modes: str | Path | None = None) -> ModalBridge:
    """A ``ModalBridge`` from an NPZ file, or from a CSV shapes file and its ``modes`` CSV (module docstring).

    Errors name the file and the array or column at fault.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no such file: {path}")
    if path.suffix.lower() == ".npz":
        if modes is not None:
            raise ValueError("modes: an NPZ file holds its own frequencies; give modes only with a CSV shapes file")
        return ModalBridge.from_nodes(**_npz_arrays(path))
    if modes is None:
        raise ValueError(f"modes: a CSV shapes file ({path}) needs its modes file (frequency_hz, damping_ratio)")
    table = _csv_table(path, "path", min_columns=3)
    mode_table = _csv_table(Path(modes), "modes", min_columns=2, max_columns=2)
    n_modes = table.shape[1] - 2
    if mode_table.shape[0] != n_modes:
        raise ValueError(f"modes: {modes} lists {mode_table.shape[0]} modes, but {path} has {n_modes} shape columns")
    return ModalBridge.from_nodes(table[:, :2], table[:, 2:], mode_table[:, 0], mode_table[:, 1])


def _npz_arrays(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [n for n in _NPZ_REQUIRED if n not in data.files]
            if missing:
                raise ValueError(f"path: {path} needs arrays {', '.join(_NPZ_REQUIRED)}; missing {', '.join(missing)}")
            return {n: np.asarray(data[n], dtype=float) for n in _NPZ_REQUIRED + _NPZ_OPTIONAL if n in data.files}
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"path: {path} is not a readable NPZ file ({exc})") from None


def _csv_table(path: Path, field: str, min_columns: int, max_columns: int | None = None) -> np.ndarray:
    """The numeric rows of a CSV file with one header line, as (n_rows, n_columns)."""
    if not path.is_file():
        raise ValueError(f"{field}: no such file: {path}")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        try:
            rows.append([float(c) for c in line.split(",")])
        except ValueError:
            raise ValueError(f"{field}: {path} row {number} is not numeric: {line[:80]!r}") from None
    if not rows:
        raise ValueError(f"{field}: {path} has no rows after its header line")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise ValueError(f"{field}: {path} rows have different numbers of columns: {sorted(widths)}")
    width = widths.pop()
    if width < min_columns or (max_columns is not None and width > max_columns):
        need = f"{min_columns}" if max_columns == min_columns else f"at least {min_columns}"
        raise ValueError(f"{field}: {path} needs {need} columns, got {width}")
    return np.array(rows)

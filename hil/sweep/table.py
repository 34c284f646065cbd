"""The results table: one row per mission, ``results.parquet`` and ``results.csv`` in the
sweep's directory, rewritten whole (each atomically: a reader never sees half a file) as
missions end.

Columns: ``point``, each axis (named by its key, e.g. ``radio.loss``), ``replicate``,
``seed``, each metric (named by its path), then ``sim_time_s``, ``wall_time_s``, ``status``
(ok, failed, timeout), ``reason``, ``scenario_sha256``, ``agc_version``, ``run_dir``
(relative to the sweep's directory). An axis whose values are lists or tables (waypoints,
obstacles) is kept as JSON text.

``known`` reads back what a directory holds for resuming: the table's rows, and the
``row.json`` of every mission directory (a sweep killed before it wrote its table), one row
per (scenario hash, seed).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pandas as pd

HEAD = ("point",)
MIDDLE = ("replicate", "seed")
TAIL = ("sim_time_s", "wall_time_s", "status", "reason", "scenario_sha256", "agc_version",
        "run_dir")
COLUMNS = HEAD + MIDDLE + TAIL
"""The columns every table has; no axis or metric may take one of these names."""
PARQUET = "results.parquet"
CSV = "results.csv"
KEPT = ("ok", "failed", "timeout")


def columns(axes: tuple[str, ...], metrics: tuple[str, ...]) -> list[str]:
    return [*HEAD, *axes, *MIDDLE, *metrics, *TAIL]


def frame(rows: list[dict], axes: tuple[str, ...], metrics: tuple[str, ...]) -> pd.DataFrame:
    """The rows as a table, in the columns' order, sorted by point and replicate."""
    cols = columns(axes, metrics)
    df = pd.DataFrame([{c: r.get(c) for c in cols} for r in rows], columns=cols)
    for c in (*axes, *metrics):
        df[c] = _typed(df[c])
    for c in ("point", "replicate"):
        df[c] = df[c].astype("int64")
    df["seed"] = df["seed"].astype("int64")
    return df.sort_values(["point", "replicate"], kind="stable").reset_index(drop=True)


def _typed(col: pd.Series) -> pd.Series:
    """One type per column: numbers as float (an int axis as int when whole), text as text,
    lists and tables as JSON text."""
    values = [v for v in col if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if values and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        if all(isinstance(v, int) for v in values) and len(values) == len(col):
            return col.astype("int64")
        return col.astype("float64")
    if values and all(isinstance(v, bool) for v in values) and len(values) == len(col):
        return col.astype("bool")
    return col.map(lambda v: None if v is None or isinstance(v, float) and math.isnan(v)
                   else v if isinstance(v, str) else json.dumps(v)).astype("object")


def write(out: Path, df: pd.DataFrame) -> None:
    """``results.parquet`` and ``results.csv``, each replaced atomically."""
    for name, save in ((PARQUET, lambda p: df.to_parquet(p, index=False)),
                       (CSV, lambda p: df.to_csv(p, index=False))):
        tmp = out / f".{name}.tmp"
        save(tmp)
        os.replace(tmp, out / name)


def read(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / PARQUET)


def known(out: Path) -> dict[tuple[str, int], dict]:
    """(scenario_sha256, seed) -> the row of every mission already done there."""
    rows: list[dict] = []
    if (out / PARQUET).exists():
        df = read(out)
        rows += df.astype(object).where(df.notna(), None).to_dict("records")
    for path in sorted((out / "missions").glob("*/row.json")):
        try:
            rows.append(json.loads(path.read_text()))
        except (OSError, ValueError):
            continue  # cut short by a kill: that mission runs again
    found: dict[tuple[str, int], dict] = {}
    for row in rows:  # an ok row wins; else the latest (mission directories sort by time)
        if row.get("status") not in KEPT:
            continue
        k = (row["scenario_sha256"], int(row["seed"]))
        if k not in found or found[k]["status"] != "ok":
            found[k] = row
    return found

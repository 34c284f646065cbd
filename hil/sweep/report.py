"""A sweep's report, from its directory (``results.parquet`` and ``sweep.json``): each metric
against each axis, the mean over seeds with its 95 % interval (Student's t over the missions
that ran to their end, ``ok``), one line per combination of the other axes, and every seed's
value as a dot; then ``report.md`` with the table of points and the failures.

The figures are ``matplotlib.figure.Figure`` objects saved as PNG (no pyplot: no global
state, safe beside a progress bar or in a worker). Text metrics are tabulated, not drawn.
"""

from __future__ import annotations

import json
import math
import numbers
import re
from pathlib import Path

import pandas as pd

from agc.hil.sweep import SweepError, table

T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)
"""Student's t, 97.5 % quantile, for 1-30 degrees of freedom."""
Z_975 = 1.959964
MAX_LINES = 8


def t_975(dof: int) -> float:
    """The 97.5 % quantile of Student's t (a table to 30, then its expansion in 1/dof, within
    1e-4 of the exact value)."""
    if dof <= len(T_975):
        return T_975[dof - 1]
    z = Z_975
    return z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)


def interval(values) -> tuple[int, float | None, float | None]:
    """(n, mean, half-width of the 95 % interval of the mean; None for n < 2)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return 0, None, None
    mean = sum(v) / len(v)
    if len(v) < 2:
        return len(v), mean, None
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))
    return len(v), mean, t_975(len(v) - 1) * sd / math.sqrt(len(v))


def _numeric(df: pd.DataFrame, metric: str) -> bool:
    return pd.api.types.is_numeric_dtype(df[metric])


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")


def figure(df: pd.DataFrame, metric: str, axis: str | None, axes: tuple[str, ...]):
    """``metric`` against ``axis`` (None: the seeds of the one point), over the ok rows."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    others = [a for a in axes if a != axis]
    groups = list(df.groupby(others, dropna=False, sort=True)) if others else [((), df)]
    x_of = _positions(df, axis, ax)
    for label, group in groups[:MAX_LINES]:
        xs, means, halves = [], [], []
        keys = sorted(group[axis].dropna().unique(), key=_order) if axis else [None]
        for value in keys:
            rows = group if axis is None else group[group[axis] == value]
            _, mean, half = interval(rows[metric])
            if mean is not None:  # some values (n > 0)
                xs.append(x_of(value))
                means.append(mean)
                halves.append(half or 0.0)
                ax.plot([x_of(value)] * len(rows), rows[metric], ".", color="0.6", ms=4)
        text = ", ".join(f"{a} = {_cell(v)}" for a, v in zip(others, _tuple(label),
                                                            strict=False))
        ax.errorbar(xs, means, yerr=halves, marker="o", capsize=4, label=text or None)
    if others and len(groups) > 1:
        ax.legend(fontsize="small", title=None if len(groups) <= MAX_LINES else
                  f"first {MAX_LINES} of {len(groups)}")
    ax.set_xlabel(axis or "all seeds of the point")
    ax.set_ylabel(metric)
    ax.set_title(f"{metric}: mean and 95 % interval over seeds", fontsize="medium")
    ax.grid(True, alpha=0.3)
    return fig


def _tuple(label) -> tuple:
    return label if isinstance(label, tuple) else (label,)


def _order(v):
    """Numbers by value (numpy's too: a column's ``unique()`` gives ``numpy.int64``, which is
    no ``int``), then text."""
    return (0, float(v), "") if isinstance(v, numbers.Real) else (1, 0.0, str(v))


def _positions(df: pd.DataFrame, axis: str | None, ax):
    """x of an axis value: itself for a numeric axis, else its rank (labelled)."""
    if axis is None:
        ax.set_xticks([])
        return lambda v: 0.0
    if pd.api.types.is_numeric_dtype(df[axis]):
        return float
    values = sorted(df[axis].dropna().unique(), key=_order)
    ax.set_xticks(range(len(values)), [str(v)[:20] for v in values], rotation=20)
    return values.index


def drawn_axes(df: pd.DataFrame, axes: tuple[str, ...]) -> tuple[tuple[str, ...], dict]:
    """The axes to draw against, and for each one left out the axis it follows.

    An axis *follows* another when, over the sweep's points, each value of the other comes
    with one value of it: drawn against it, its figure says nothing the other's does not
    (a team size's points set each new robot's slot with a dozen keys, every one an axis).
    An axis is left out when it follows a finer one, or one listed before it that follows
    it back (two that change together: the first is drawn)."""
    points = df.drop_duplicates("point")[list(axes)] if "point" in df else df[list(axes)]
    cells = points.astype(object).where(points.notna(), "(base)").astype(str)

    def follows(b: str, a: str) -> bool:
        return bool((cells.groupby(a)[b].nunique() <= 1).all())

    followed: dict[str, str] = {}
    for i, b in enumerate(axes):
        for j, a in enumerate(axes):
            if a != b and follows(b, a) and (not follows(a, b) or j < i):
                followed[b] = a
                break
    return tuple(a for a in axes if a not in followed), followed


def write_report(out: Path) -> Path:
    """Figures in ``out/report/`` and ``out/report.md``; its path. Raises ``SweepError`` for a
    directory without results."""
    try:
        info = json.loads((out / "sweep.json").read_text())
        df = table.read(out)
    except (OSError, ValueError) as exc:
        raise SweepError(f"{out}: not a sweep's directory with results ({exc})") from None
    axes, metrics = tuple(info["axes"]), tuple(info["metrics"])
    ok = df[df["status"] == "ok"]
    drawn, followed = drawn_axes(df, axes) if axes else ((), {})
    pictures = []
    (out / "report").mkdir(exist_ok=True)
    for metric in metrics:
        if ok.empty or not _numeric(ok, metric) or ok[metric].isna().all():
            continue
        for axis in drawn or (None,):
            name = f"{_slug(metric)}--{_slug(axis) if axis else 'seeds'}.png"
            figure(ok, metric, axis, drawn).savefig(out / "report" / name, dpi=100)
            pictures.append((metric, axis, name))
    path = out / "report.md"
    path.write_text(markdown(info, df, pictures, followed))
    return path


def _followers_text(followed: dict) -> list[str]:
    """Which axes are not drawn on their own, grouped by the axis they follow."""
    by_axis: dict[str, list[str]] = {}
    for b, a in followed.items():
        while a in followed:  # to the drawn axis
            a = followed[a]
        by_axis.setdefault(a, []).append(b)
    lines = []
    for a, bs in by_axis.items():
        shown = ", ".join(f"`{b}`" for b in bs[:3])
        more = f" and {len(bs) - 3} more" if len(bs) > 3 else ""
        lines.append(f"- {shown}{more} change with `{a}`: drawn against it only")
    return lines


def markdown(info: dict, df: pd.DataFrame, pictures: list, followed: dict | None = None) -> str:
    axes, metrics = info["axes"], info["metrics"]
    counts = df["status"].value_counts()
    statuses = ", ".join(f"{counts.get(s, 0)} {s}" for s in table.KEPT)
    versions = ", ".join(sorted(df["agc_version"].unique()))
    lines = [f"# Sweep {info['name']}", "",
             f"Missions in the table: {len(df)} of {info['missions']} ({statuses}); base "
             f"scenario `{info['scenario']}`, sweep seed {info['seed']}, seeds per point: "
             f"{info['seeds']}; agc {versions}.",
             "", "Each figure is the mean over the seeds that ran to their end (`ok`) ± the "
             "half-width of its 95 % interval (Student's t); n is how many.", ""]
    if followed:
        lines += ["Axes that change with another over the points (each value of the other "
                  "comes with one of theirs), left out of the figures and the table below "
                  "(`results.csv` has them):", "", *_followers_text(followed), ""]
    lines += _point_table(df, [a for a in axes if a not in (followed or {})], metrics)
    bad = df[df["status"] != "ok"]
    if not bad.empty:
        lines += ["", "## Missions that did not run to their end", "",
                  "| point | replicate | seed | status | reason | run |", "| --- " * 6 + "|"]
        lines += [f"| {r.point} | {r.replicate} | {r.seed} | {r.status} | {r.reason} | "
                  f"{r.run_dir or ''} |" for r in bad.itertuples()]
    if pictures:
        lines += ["", "## Figures", ""]
        for metric, axis, name in pictures:
            lines += [f"### {metric}" + (f" against {axis}" if axis else ""), "",
                      f"![{metric}](report/{name})", ""]
    return "\n".join(lines).rstrip() + "\n"


def _point_table(df: pd.DataFrame, axes: list, metrics: list) -> list[str]:
    head = ["point", *axes, "n", *metrics]
    out = ["| " + " | ".join(f"`{h}`" if h in axes or h in metrics else h for h in head)
           + " |", "| --- " * len(head) + "|"]
    for point, rows in df.groupby("point", sort=True):
        ok = rows[rows["status"] == "ok"]
        cells = [str(point), *(_cell(rows[a].iloc[0]) for a in axes), str(len(ok))]
        for m in metrics:
            if not _numeric(df, m):
                cells.append(", ".join(sorted({str(v) for v in ok[m].dropna()}))[:60])
                continue
            n, mean, half = interval(ok[m])
            cells.append("" if mean is None else f"{mean:.4g}" if half is None else
                         f"{mean:.4g} ± {half:.2g}")
        out.append("| " + " | ".join(cells) + " |")
    return out


def _cell(v) -> str:
    if v is None or isinstance(v, float) and math.isnan(v):
        return "(base)"
    return f"{v:g}" if isinstance(v, float) else str(v)

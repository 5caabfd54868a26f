"""Render studies as Markdown, CSV, JSON and PNG files."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from helideck.io.atomic import write_bytes, write_text
from helideck.studies.table import Table, fmt

__all__ = ["table_markdown", "table_csv", "write_tables", "to_jsonable", "write_reproduction"]


def _cell(s: str) -> str:
    return s.replace("|", "\\|")


def table_markdown(t: Table) -> str:
    lines = [f"### {t.title}", ""]
    lines.append("| " + " | ".join(_cell(c) for c in t.columns) + " |")
    lines.append("|" + "|".join("---" for _ in t.columns) + "|")
    for r in t.rows:
        lines.append("| " + " | ".join(_cell(fmt(v, t.digits)) for v in r) + " |")
    lines.append("")
    if t.source:
        lines.append(f"Source: {t.source}")
        lines.append("")
    for n in t.notes:
        lines.append(f"- {n}")
    if t.notes:
        lines.append("")
    return "\n".join(lines)


def table_csv(t: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(t.columns)
    for r in t.rows:
        w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def write_tables(out: Path, tables: list[Table]) -> list[Path]:
    paths = []
    for t in tables:
        paths.append(write_text(out / "tables" / f"{t.key}.md", table_markdown(t), make_parents=True))
        paths.append(write_text(out / "tables" / f"{t.key}.csv", table_csv(t), make_parents=True))
    return paths


def to_jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return None if not math.isfinite(v) else v
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def _fig_png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def write_reproduction(out: Path, rep: Any, prov: dict, progress: Callable[[str], None] | None = None,
                       control: Any = None) -> list[Path]:
    """Write the reproduction: tables, figures, summary and an index README.

    ``rep`` is the kinematics reproduction, ``control`` (optional) the control one
    (:mod:`helideck.studies.reproduce_control`).
    """
    from helideck.io import plots

    step = progress or (lambda s: None)
    out = Path(out)
    tables = list(rep.tables) + (list(control.tables) if control is not None else [])
    paths = write_tables(out, tables)
    step("figures")
    figs: list[tuple[str, str, bytes]] = []
    t52 = next(t for t in rep.tables if t.key == "table_5_2_fk")
    figs.append(("table_5_2_diff.png", "Table 5.2: ours minus published (phi 0.01 deg, alpha/beta 0.02 deg)",
                 plots.table_diff_png([(r[0], r[1], r[4]) for r in t52.rows], "Table 5.2: ours - published", 0.02,
                                      "deg")))
    figs.append(("discrepancy.png", "Published IK driven into the real mechanism", plots.discrepancy_png(rep.discrepancy)))
    for d in dict.fromkeys(name for name, _ in rep.workspaces):
        figs.append((f"workspace_{d}.png", f"Reachable alpha-beta per height (Fig. 5.6), {d}",
                     plots.workspace_png(rep.workspaces, d)))
    figs.append(("singularity.png", "Singularity maps at home height, both orientations",
                 plots.singularity_png(rep.singularity_maps)))
    figs.append(("singularity_heights.png", "sigma_min of the wrench matrix near the bottom, at home and near the top",
                 plots.singularity_heights_png(rep.singularity_heights)))
    if control is not None:
        for key, res in control.runs.items():
            figs.append((f"{key}.png", f"Closed-loop run {key}", _fig_png(res.plot(title=key))))
    for name, _, data in figs:
        paths.append(write_bytes(out / "figures" / name, data, make_parents=True))
    step("index")
    summary = {"summary": rep.summary, "provenance": prov}
    if control is not None:
        summary["control"] = control.summary
    paths.append(write_text(out / "summary.json", json.dumps(to_jsonable(summary), indent=2)))
    md = ["# helideck reproduce: thesis kinematics, statics, dynamics, identification and control", ""]
    md.append("Each table shows the published value, ours and the difference. Files: `tables/*.md|csv`, "
              "`figures/*.png`, `summary.json`.")
    md.append("")
    md.append("## Provenance")
    md.append("")
    md.append("```")
    md.append(json.dumps(to_jsonable(prov), indent=2))
    md.append("```")
    md.append("")
    for t in tables:
        md.append(table_markdown(t))
    md.append("## Figures")
    md.append("")
    for name, caption, _ in figs:
        md.append(f"![{caption}](figures/{name})")
        md.append("")
        md.append(f"*{caption}*")
        md.append("")
    paths.append(write_text(out / "README.md", "\n".join(md)))
    return paths

"""Tables of an evaluation report (step 4 of the protocol): the stdout table, the Markdown
report, and the JSON clean-up (NaN -> null)."""
from __future__ import annotations

import math

import numpy as np


def finite_or_none(x):
    """NaN / inf -> None (JSON null), recursively; numpy scalars -> Python numbers."""
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_none(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


COLUMNS = (  # (key, header, scale, format)
    ("skeletons", "skel", 1, "d"), ("clips", "clips", 1, "d"), ("fid", "FID", 1, ".3f"),
    ("diversity", "Div", 1, ".3f"), ("skate", "Skate", 1, ".3f"), ("slide", "Slide(1e-2L)", 100, ".3f"),
    ("text_top1", "Top-1", 1, ".2f"), ("text_top3", "Top-3", 1, ".2f"), ("r_precision_1", "R@1", 1, ".2f"),
    ("travel", "travel", 1, ".2f"), ("lift", "lift", 1, ".2f"), ("articulation", "artic", 1, ".1f"),
    ("jitter", "jitter", 1, ".2f"), ("penetration", "penetr", 1, ".3f"),
)


def format_cell(value, scale, fmt) -> str:
    """One table cell: `value * scale` in `fmt`, "-" for a missing or non-finite value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value * scale if scale != 1 else value, fmt)


def _rows(report: dict) -> list[tuple[str, dict]]:
    rows = [(g, m) for g, m in report["groups"].items()]
    rows.append(("overall", report["overall"]))
    return rows


def format_table(report: dict) -> str:
    """The plain-text table printed to stdout (one row per group, then overall)."""
    rows = [["group"] + [h for _, h, _, _ in COLUMNS]]
    for name, m in _rows(report):
        rows.append([name] + [format_cell(m.get(k), s, f) for k, _, s, f in COLUMNS])
    ref = report.get("reference") or {}
    if ref.get("clips"):
        rows.append(["reference"] + [format_cell(ref.get(k), s, f) if k in ref else "" for k, _, s, f in COLUMNS])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"{report['split']} ({report['prompts']} prompts x {report['samples']} samples = "
             f"{report['clips']} clips, {report['frames']} frames; checkpoint {report['checkpoint']})"]
    for n, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
        if n == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(rows, first: str, columns) -> list[str]:
    """Markdown lines of a table: one row per (name, metrics dict), columns as in COLUMNS."""
    head = [first] + [h for _, h, _, _ in columns]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, m in rows:
        out.append("| " + " | ".join([name] + [format_cell(m.get(k), s, f) for k, _, s, f in columns]) + " |")
    return out


def format_markdown(report: dict) -> str:
    """The report as Markdown: groups, skeletons, the reference, the setup."""
    cols = list(COLUMNS)
    cols.insert(3, ("fid_raw", "FID raw", 1, ".1f"))

    steps = report["steps"] or "model default"
    cfg = report["cfg"] if report["cfg"] is not None else "model default"
    lines = [f"# Evaluation: {report['split']}", "",
             f"Checkpoint `{report['checkpoint']}`; {report['prompts']} prompts x {report['samples']} samples "
             f"= {report['clips']} clips of {report['frames']} frames; seed {report['seed']}; steps {steps}, "
             f"CFG {cfg}.", "",
             "FID: kinetic features vs the reference clips per skeleton, z-scored with the reference "
             "statistics (FID raw: not z-scored), unweighted mean over skeletons; Div: mean pairwise "
             "joint distance among a prompt's samples (topology diameters); Skate / Slide: clips of rigs "
             "with contact joints (Slide in 10^-2 rest root heights); Top-1 / Top-3 / R@1: the zoo "
             "action judge against each prompt's action (R@1: among the split's actions); travel / lift "
             "in body heights, articulation in degrees per frame, jitter: mean second difference of the "
             "joint positions per frame in 10^-2 body heights, penetration: the worst, body heights.", ""]
    lines += markdown_table(_rows(report), "group", cols)
    lines += ["", "## Per skeleton", ""]
    skel_cols = [("joints", "joints", 1, "d")] + cols[1:]
    lines += markdown_table(list(report["skeletons"].items()), "skeleton", skel_cols)
    ref = report.get("reference") or {}
    if ref.get("clips"):
        keep = [c for c in cols if c[0] in ref]
        lines += ["", f"## Reference clips ({ref['clips']})", "",
                  "The same metrics on the reference clips themselves (the ceiling for Skate, Slide, "
                  "the judge and the control figures):", ""]
        lines += markdown_table([("reference", ref)], "", keep)
    t = report.get("text_model", {})
    lines += ["", f"Text judge: {t.get('path')} (zoo test top-1 {format_cell(t.get('zoo_test_top1'), 1, '.3f')}, "
              f"shuffled labels {format_cell(t.get('zoo_shuffled_top1'), 1, '.3f')}); "
              f"{report['overall'].get('text_unmapped', 0)} clip(s) with prompts of no known action "
              "(not scored)."]
    if report.get("notes"):
        lines += ["", "Notes:", ""] + [f"- {n}" for n in report["notes"]]
    return "\n".join(lines) + "\n"

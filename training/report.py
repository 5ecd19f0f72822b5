"""Writing an evaluation: report.json, report.md in the layout of tables 5-2..5-5, PNG figures.

Figures: ``curves_head_rotation.png`` / ``curves_head_vertical.png`` (a few intention curves per
motion class from the test data, in the manner of figures 3-10 and 3-13), ``frame_skipping.png``
(intent accuracy against the skip step n, as figures 5-7 / 5-8) and ``accuracy.png`` (every
method's pose and intent accuracy).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wheelintent.dataset.format import LABELS
from wheelintent.training.methods import TASK_FAMILY

TABLES = {
    ("head_rotation", "pose"): (
        "5-2",
        "Single-frame pose classification rate of heads in rotation",
    ),
    ("head_rotation", "intent"): ("5-3", "10-frame intent recognition rate for heads in rotation"),
    ("head_vertical", "pose"): (
        "5-4",
        "Single-frame pose classification rate of heads in vertical motion",
    ),
    ("head_vertical", "intent"): (
        "5-5",
        "10-frame intent recognition rate for heads in vertical motion",
    ),
    ("hand_rotation", "pose"): (
        "5-6",
        "Single-frame pose classification rate of hands in rotation",
    ),
    ("hand_rotation", "intent"): ("5-7", "10-frame intent recognition rate for hands in rotation"),
    ("hand_vertical", "pose"): (
        "5-8",
        "Single-frame pose classification rate of hands in vertical motion",
    ),
    ("hand_vertical", "intent"): (
        "5-9",
        "10-frame intent recognition rate for hands in vertical motion",
    ),
}
REPORT_TASKS = ("head_rotation", "head_vertical", "hand_rotation", "hand_vertical")
INTENT_ORDER = {
    "head_rotation": ("centre", "right", "left"),
    "head_vertical": ("centre", "up", "down"),
    "hand_rotation": ("centre", "right", "left"),
    "hand_vertical": ("centre", "up", "down"),
}
POSE_ORDER = dict(INTENT_ORDER)
#: features plotted per task when the method's feature names contain them (figures 3-10, 3-13;
#: hands: 4-7 symmetry means, 4-9 rotation template matches, 4-14 ellipse angle, 4-11 vertical
#: template matches, 4-16 HOG components)
PLOT_FEATURES = {
    "head_rotation": ("cog", "intercept"),
    "head_vertical": ("d_centre", "d_up", "d_down"),
    "hand_rotation": ("sym_mean", "mr_centre", "mr_right", "mr_left"),
    "hand_vertical": ("phi", "mv_centre", "mv_up", "mv_down", "hog_h", "hog_d1", "hog_d2"),
}


def _pct(x: float | None) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


def _class_rows(
    per: dict[str, dict[str, int]], order: tuple[str, ...], train: dict[str, int] | None
) -> list[str]:
    rows = []
    tn = tc = ttr = 0
    for label in [*order, *[k for k in per if k not in order]]:
        if label not in per:
            continue
        n, c = per[label]["n"], per[label]["correct"]
        tr = train.get(label) if train else None
        tn, tc = tn + n, tc + c
        ttr += tr or 0
        rows.append(
            f"| | {label} | {tr if tr is not None else '—'} | "
            f"{n} | {c} | {n - c} | {_pct(c / n if n else None)} |"
        )
    rows.append(
        f"| | **total** | {ttr if train else '—'} | {tn} | {tc} "
        f"| {tn - tc} | **{_pct(tc / tn if tn else None)}** |"
    )
    return rows


def thesis_table(rep: dict[str, Any], task: str, level: str, by: str = "intent") -> list[str]:
    """One of tables 5-2..5-5: per method, per class counts, correct, incorrect and rate."""
    entries = [r for r in rep["results"] if r["task"] == task and r["level"] == level]
    if not entries:
        return []
    num, title = TABLES[(task, level)]
    head = "| Method | Class | Training set | Testing set | Correct | Incorrect | Rate |"
    lines = []
    train_counts = (rep.get("training_counts") or {}).get(task, {}).get(level)
    if level == "intent" and by == "intent":
        lines += [
            f"### Table {num}: {title} (three intents, as the thesis counts them)",
            "",
            head,
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in entries:
            lines.append(f"| **{r['method']}** | | | | | | |")
            lines += _class_rows(r["per_intent"], INTENT_ORDER[task], None)
    elif level == "intent":
        lines += [
            f"### Table {num}b: {title} (five motion classes)",
            "",
            head,
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in entries:
            lines.append(f"| **{r['method']}** | | | | | | |")
            lines += _class_rows(r["per_class"], LABELS[TASK_FAMILY[task]], train_counts)
    else:
        lines += [
            f"### Table {num}: {title}",
            "",
            head,
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in entries:
            lines.append(f"| **{r['method']}** | | | | | | |")
            lines += _class_rows(r["per_class"], POSE_ORDER[task], train_counts)
    return [*lines, ""]


def confusion_md(r: dict[str, Any]) -> list[str]:
    """A confusion matrix as a markdown table (rows true, columns predicted, then none)."""
    conf = r["confusion"]
    lines = [
        "| true \\ predicted | " + " | ".join(conf["columns"]) + " |",
        "| --- |" + " --- |" * len(conf["columns"]),
    ]
    for label, row in zip(conf["rows"], conf["matrix"], strict=True):
        lines.append(f"| {label} | " + " | ".join(str(v) for v in row) + " |")
    return lines


def summary_rows(rep: dict[str, Any]) -> list[str]:
    lines = [
        "| Method | Task | Level | n | Accuracy | Intent accuracy (3 intents) | Undecided |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rep["results"]:
        lines.append(
            f"| {r['method']} | {r['task']} | {r['level']} | {r['n']} | {_pct(r['accuracy'])} | "
            f"{_pct(r.get('intent_accuracy')) if r['level'] == 'intent' else ''} "
            f"| {r['undecided']} |"
        )
    return lines


def skip_table(rep: dict[str, Any]) -> list[str]:
    """Section 5.4: intent accuracy (three intents) per method for n = 1..5."""
    rows = rep.get("frame_skipping") or []
    if not rows:
        return []
    ns = sorted({r["n"] for r in rows})
    kept = {r["n"]: r["kept_frames"] for r in rows}
    lines = [
        "| Method | Task | refill | " + " | ".join(f"n={n} ({kept[n]} frames)" for n in ns) + " |",
        "| --- | --- | --- |" + " --- |" * len(ns),
    ]
    keys = []
    for r in rows:
        if (r["method"], r["task"]) not in keys:
            keys.append((r["method"], r["task"]))
    for m, t in keys:
        got = {r["n"]: r for r in rows if r["method"] == m and r["task"] == t}
        mode = next((r["refill"] for r in got.values() if r["refill"] != "none"), "none")
        cells = [
            f"{_pct(got[n]['intent_accuracy'])} / {_pct(got[n]['accuracy'])}" if n in got else ""
            for n in ns
        ]
        lines.append(f"| {m} | {t} | {mode} | " + " | ".join(cells) + " |")
    return lines


#: report.md's caption of each figure file
FIGURE_CAPTIONS = {
    "curves_head_rotation.png": ("Intention curves per motion class (test data), as figure 3-10."),
    "curves_head_vertical.png": (
        "Intention curves (eigenspace distances) per motion class (test data), as figure 3-13."
    ),
    "curves_hand_rotation.png": (
        "Intention curves per motion class (test data): symmetry means (figure 4-7) "
        "and finger-template matches (figure 4-9)."
    ),
    "curves_hand_vertical.png": (
        "Intention curves per motion class (test data): ellipse angle (figure 4-14), "
        "finger-template matches (figure 4-11), HOG components (figure 4-16)."
    ),
    "frame_skipping.png": (
        "Intent accuracy against the skip step n (section 5.4, figures 5-7/5-8)."
    ),
    "accuracy.png": "Accuracy of every method at pose and intent level.",
}


def _header_md(rep: dict[str, Any]) -> list[str]:
    """The title, what was evaluated on which subjects, and the summary table."""
    return [
        "# Evaluation report",
        "",
        f"Bundle: `{rep.get('bundle', '?')}`  ",
        f"Evaluation data: {', '.join(f'`{d}`' for d in rep['datasets'])}  ",
        f"Evaluation subjects ({len(rep['subjects'])}): {', '.join(rep['subjects'])}  ",
        "Training subjects: "
        + (
            ", ".join(rep["training_subjects"])
            if rep.get("training_subjects")
            else "not recorded by the bundle"
        ),
        "",
        "Every number is on subjects held out from training. A method that cannot decide is "
        "counted wrong (column `none`).",
        "",
        "## Summary",
        "",
        *summary_rows(rep),
        "",
    ]


def _confusions_md(rep: dict[str, Any]) -> list[str]:
    """One confusion matrix per result."""
    out: list[str] = []
    if rep["results"]:
        out += ["## Confusion matrices", ""]
        for r in rep["results"]:
            out += [
                f"**{r['method']}** — {r['task']}, {r['level']} (n = {r['n']})",
                "",
                *confusion_md(r),
                "",
            ]
    return out


def _frame_skipping_md(rep: dict[str, Any]) -> list[str]:
    """Section 5.4: accuracy with every n-th frame kept."""
    if not rep.get("frame_skipping"):
        return []
    return [
        "## Frame skipping (section 5.4)",
        "",
        "Every n-th frame of each window kept (frames "
        "n, 2n, ...), the curve refilled to 10 points "
        f"by random interpolation (seed {rep.get('seed', 0)}). Cells: intent accuracy (three "
        "intents) / motion-class accuracy (five classes). "
        "`refill`: `curve` = the intention curve "
        "is thinned and refilled as in the thesis; "
        "`frame_blend` = the method exposes no curve, "
        "so refilled frames are blends of the kept frames.",
        "",
        *skip_table(rep),
        "",
    ]


def _stationary_md(rep: dict[str, Any]) -> list[str]:
    """Windows slid over the stationary clips: what fired."""
    if not rep.get("stationary"):
        return []
    return [
        "## Stationary clips",
        "",
        "Windows slid (stride 10 frames) over the "
        "stationary clips (a still hand: sway, no intended "
        "motion), through each method's own window rule: `fired` should be 0.",
        "",
        "| Method | Task | Windows | Fired a motion | Undecided (hold) |",
        "| --- | --- | --- | --- | --- |",
        *[
            f"| {r['method']} | {r['task']} | {r['windows']} | {r['fired']} | {r['undecided']} |"
            for r in rep["stationary"]
        ],
        "",
    ]


def _figures_md(figures: list[str]) -> list[str]:
    """Each figure with its caption."""
    if not figures:
        return []
    out = ["## Figures", ""]
    for f in figures:
        out += [f"![{f}]({f})", "", FIGURE_CAPTIONS.get(f, ""), ""]
    return out


def render_markdown(rep: dict[str, Any], figures: list[str]) -> str:
    """The whole report.md."""
    out = _header_md(rep)
    for task in REPORT_TASKS:
        for level in ("pose", "intent"):
            out += thesis_table(rep, task, level)
            if level == "intent":
                out += thesis_table(rep, task, level, by="class")
    out += (
        _confusions_md(rep) + _frame_skipping_md(rep) + _stationary_md(rep) + _figures_md(figures)
    )
    return "\n".join(out) + "\n"


def _pyplot() -> Any:
    """matplotlib's pyplot on the file-only Agg backend (imported lazily: a training extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: Path) -> bool:
    """Lay out, write and close one figure; True (it was written)."""
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _plot_curves(task: str, fig_data: dict[str, Any], path: Path) -> bool:
    plt = _pyplot()

    names = fig_data["feature_names"]
    wanted = [i for i, n in enumerate(names) if n in PLOT_FEATURES[task]] or list(
        range(min(3, len(names)))
    )
    curves = fig_data["curves"]
    classes = [c for c in LABELS[TASK_FAMILY[task]] if c in curves] + [
        c for c in curves if c not in LABELS[TASK_FAMILY[task]]
    ]
    if not classes or not wanted:
        return False
    fig, axes = plt.subplots(
        len(wanted),
        len(classes),
        figsize=(2.6 * len(classes), 2.2 * len(wanted)),
        squeeze=False,
        sharex=True,
    )
    for col, label in enumerate(classes):
        arr = np.asarray(curves[label], dtype=float)
        for row, fi in enumerate(wanted):
            ax = axes[row][col]
            for c in arr:
                ax.plot(range(1, len(c) + 1), c[:, fi], marker=".", linewidth=1)
            if row == 0:
                ax.set_title(label.replace("_", " "), fontsize=9)
            if col == 0:
                ax.set_ylabel(names[fi], fontsize=9)
            ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("frame", fontsize=8)
    fig.suptitle(
        f"{task.replace('_', ' ')}: intention curves per motion class (test data)", fontsize=10
    )
    return _save(plt, fig, path)


def _plot_skip(rep: dict[str, Any], path: Path) -> bool:
    plt = _pyplot()

    rows = rep.get("frame_skipping") or []
    if not rows:
        return False
    tasks = [t for t in REPORT_TASKS if any(r["task"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.5), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        methods = []
        for r in rows:
            if r["task"] == task and r["method"] not in methods:
                methods.append(r["method"])
        colours = plt.get_cmap("tab20")
        for i, m in enumerate(methods):
            got = sorted(
                (r["n"], r["intent_accuracy"])
                for r in rows
                if r["task"] == task and r["method"] == m
            )
            ax.plot(
                [g[0] for g in got],
                [100 * (g[1] or 0) for g in got],
                marker="os^vD"[i % 5],
                linestyle=("-", "--", ":")[(i // 5) % 3],
                color=colours(i % 20),
                label=m,
            )
        ax.set_xticks(sorted({r["n"] for r in rows}))
        ax.set_xlabel("every n-th frame kept")
        ax.set_ylabel("intent accuracy (%)")
        ax.set_title(task.replace("_", " "))
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, path)


def _plot_accuracy(rep: dict[str, Any], path: Path) -> bool:
    plt = _pyplot()

    res = [r for r in rep["results"] if r["accuracy"] is not None]
    if not res:
        return False
    labels = [f"{r['method']}\n{r['level']}" for r in res]
    values = [
        100 * (r.get("intent_accuracy") if r["level"] == "intent" else r["accuracy"]) for r in res
    ]
    colours = ["tab:blue" if r["task"].endswith("_rotation") else "tab:orange" for r in res]
    fig, ax = plt.subplots(figsize=(max(5.0, 0.7 * len(res)), 3.8))
    ax.bar(range(len(res)), values, color=colours)
    ax.set_xticks(range(len(res)), labels, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("accuracy (%) (intent: 3 intents)")
    ax.set_ylim(0, 100)
    ax.set_title("held-out subjects: blue = rotation, orange = vertical")
    return _save(plt, fig, path)


def write_report(rep: dict[str, Any], out_dir: str | Path) -> Path:
    """Write report.json, the figures and report.md into ``out_dir``; return report.md's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig_data = rep.get("_figures") or {}
    figures = []
    for task, data in fig_data.items():
        name = f"curves_{task}.png"
        if _plot_curves(task, data, out / name):
            figures.append(name)
    if _plot_skip(rep, out / "frame_skipping.png"):
        figures.append("frame_skipping.png")
    if _plot_accuracy(rep, out / "accuracy.png"):
        figures.append("accuracy.png")
    clean = {k: v for k, v in rep.items() if not k.startswith("_")}
    clean["figures"] = figures
    (out / "report.json").write_text(json.dumps(clean, indent=1) + "\n", encoding="utf-8")
    md = out / "report.md"
    md.write_text(render_markdown(clean, figures), encoding="utf-8")
    return md


def summary_text(rep: dict[str, Any]) -> str:
    """A short plain-text summary for the terminal."""
    lines = [f"{'method':<24} {'task':<14} {'level':<7} {'n':>5} {'acc':>7} {'intent3':>8}"]
    for r in rep["results"]:
        ia = _pct(r.get("intent_accuracy")) if r["level"] == "intent" else ""
        lines.append(
            f"{r['method']:<24} {r['task']:<14} {r['level']:<7} "
            f"{r['n']:>5} {_pct(r['accuracy']):>7} {ia:>8}"
        )
    skip = rep.get("frame_skipping") or []
    if skip:
        lines.append(
            "frame skipping, intent accuracy (3 intents) for n = "
            + ",".join(str(n) for n in sorted({r["n"] for r in skip}))
        )
        keys = []
        for r in skip:
            if (r["method"], r["task"]) not in keys:
                keys.append((r["method"], r["task"]))
        for m, t in keys:
            vals = [
                _pct(r["intent_accuracy"])
                for r in sorted(skip, key=lambda r: r["n"])
                if r["method"] == m and r["task"] == t
            ]
            lines.append(f"  {m:<22} {t:<14} " + " ".join(f"{v:>7}" for v in vals))
    return "\n".join(lines)

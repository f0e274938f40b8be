"""Tables and plots of benchmark rows, in the paper's layout, and the merge of shards.

Table II layout: per family, one block per team size n with the rows S (success rate), T (mean
planning time, s) and L (mean path length, m), one column per method; a second table per family
gives smoothness, energy, the minimum distances and the goal-extraction time, a third the
outcomes. S is over all cases; every other metric over the successful cases only ("-" where
there are none), as in the prior work. Marks in place of the paper's shading: `~x~` (grey) for a
method whose S < 0.5 at that n, `**x**` (bold) for the best value among the methods with S >= 0.8.
"""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from lhd.evaluation.bench.experiments import FAMILIES
from lhd.evaluation.bench.runner import Store, StoreError
from lhd.io import atomic_write_bytes, atomic_write_text

# (row key, label, format, better): "max", "min" or None (not marked)
MAIN = (("success", "S", "{:.2f}", "max"), ("planning_time_s", "T (s)", "{:.2f}", "min"),
        ("path_length_m", "L (m)", "{:.2f}", "min"))
EXTRA = (("smoothness", "smoothness (m/s)", "{:.3f}", "min"), ("energy", "energy (m^2/s)", "{:.2f}", "min"),
         ("min_obstacle_distance_m", "min dist obstacles (m)", "{:.3f}", "max"),
         ("min_robot_distance_m", "min dist robots (m)", "{:.3f}", "max"),
         ("goal_time_s", "goal extraction (s)", "{:.3f}", None))
LEGEND = ("Marks: `~x~` = grey in the paper (S < 0.5 for that method and n); `**x**` = bold (best among "
          "the methods with S >= 0.8). S over all cases, other metrics over successful cases only; "
          "'-': no successful case. T includes goal extraction for the baselines.")


def summary(rows: list[dict], key: str) -> float:
    if key == "success":
        return float(np.mean([r["success"] for r in rows])) if rows else math.nan
    vals = [r[key] for r in rows if r["success"] and key in r and r[key] is not None and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else math.nan


def _cells(groups: dict[str, list[dict]], metrics) -> dict[tuple[str, str], str]:
    """(method, metric key) -> formatted, marked cell of one (family, n) block."""
    succ = {m: summary(rows, "success") for m, rows in groups.items()}
    good = [m for m, s in succ.items() if s >= 0.8]
    out = {}
    for key, _, fmt, better in metrics:
        vals = {m: summary(rows, key) for m, rows in groups.items()}
        best = None
        cand = [vals[m] for m in good if not math.isnan(vals[m])]
        if better and cand:
            best = max(cand) if better == "max" else min(cand)
        for m, v in vals.items():
            text = "-" if math.isnan(v) else fmt.format(v)
            if text != "-" and best is not None and m in good and v == best:
                text = f"**{text}**"
            elif succ[m] < 0.5:
                text = f"~{text}~"
            out[(m, key)] = text
    return out


def _cases(rows: list[dict], family: str, n: int, method: str) -> list[dict]:
    """The rows of one method on one family at team size n."""
    return [r for r in rows if r["family"] == family and r["robots"] == n and r["method"] == method]


def _block_table(rows: list[dict], family: str, methods: list[str], robots: list[int], metrics) -> list[str]:
    lines = ["| n | metric | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for n in robots:
        groups = {m: _cases(rows, family, n, m) for m in methods}
        if not any(groups.values()):
            continue
        cells = _cells(groups, metrics)
        for k, (key, label, _, _) in enumerate(metrics):
            lines.append(f"| {n if k == 0 else ''} | {label} | " + " | ".join(cells[(m, key)] for m in methods) + " |")
    return lines


def outcome_counts(rows: list[dict]) -> str:
    """'3/3 ok' or '1 crash, 2 goal_not_reached, ...': what happened in a group of cases."""
    counts: dict[str, int] = {}
    for r in rows:
        if r.get("outcome") != "ok":
            counts[r.get("outcome", "?")] = counts.get(r.get("outcome", "?"), 0) + 1
        elif not r["success"]:
            for s in sorted({s for s in r.get("robot_status", []) if s not in ("reached", "not_validated")}):
                counts[s] = counts.get(s, 0) + 1
    ok = sum(1 for r in rows if r["success"])
    return f"{ok}/{len(rows)} solved" + "".join(f", {k} x{v}" for k, v in sorted(counts.items()))


def _outcomes(rows, family, methods, robots) -> list[str]:
    lines = ["| n | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for n in robots:
        sel = [_cases(rows, family, n, m) for m in methods]
        if any(sel):
            lines.append(f"| {n} | " + " | ".join(outcome_counts(s) for s in sel) + " |")
    return lines


def _by_variant(rows, family, methods, robots) -> list[str]:
    """Solved / cases per fixed layout (variant), one row per (n, method), and what each variant is:
    where a method's failures gather in a few layouts, this is where a reader sees it."""
    from lhd.scenes.families import variant_label
    variants = sorted({r["variant"] for r in rows if r["family"] == family})
    lines = ["| n | method | " + " | ".join(f"v{v}" for v in variants) + " |",
             "|---|---|" + "---|" * len(variants)]
    for n in robots:
        for m in methods:
            sel = _cases(rows, family, n, m)
            if not sel:
                continue
            cells = []
            for v in variants:
                vs = [r for r in sel if r["variant"] == v]
                cells.append(f"{sum(1 for r in vs if r['success'])}/{len(vs)}" if vs else "")
            lines.append(f"| {n} | {m} | " + " | ".join(cells) + " |")
    labels = [f"v{v}: {label}" for v in variants if (label := variant_label(family, v))]
    return lines + (["", "Variants (layout parameters, map units): " + "; ".join(labels) + "."] if labels else [])


def family_order(rows: list[dict]) -> list[str]:
    """The families of the rows, the paper's four in its order (FAMILIES) first, then any other by name."""
    present = {r["family"] for r in rows}
    return [f for f in FAMILIES if f in present] + sorted(present - set(FAMILIES))


def table2_markdown(rows: list[dict]) -> str:
    methods = sorted({r["method"] for r in rows}, key=_method_order)
    families = family_order(rows)
    robots = sorted({r["robots"] for r in rows})
    out = ["# Table II: lhd against the baselines", "", LEGEND, "", _provenance(rows), ""]
    for f in families:
        cases = len({(r["variant"], r["case"], r["robots"]) for r in rows if r["family"] == f})
        out += [f"## {f} ({cases} problems)", "", *_block_table(rows, f, methods, robots, MAIN), "",
                "Further metrics:", "", *_block_table(rows, f, methods, robots, EXTRA), "",
                "Outcomes (cases; failure statuses counted once per case):", "", *_outcomes(rows, f, methods, robots), "",
                "Solved by variant (fixed layout):", "", *_by_variant(rows, f, methods, robots), ""]
    return "\n".join(out)


def _method_order(m: str):
    from lhd.evaluation.bench.methods import METHODS
    return (METHODS.index(m) if m in METHODS else len(METHODS), m)


def _provenance(rows: list[dict]) -> str:
    machines = sorted({f"{r['machine'].get('cpu', '?')} x{r['machine'].get('cores', '?')}" for r in rows
                       if "machine" in r})
    cutoffs = sorted({r.get("cutoff_s") for r in rows if r.get("cutoff_s") is not None})
    solvers = sorted({r["solver"] for r in rows if r.get("solver")})
    return (f"{len(rows)} rows; cutoff per case {', '.join(f'{c:g} s' for c in cutoffs)}; "
            f"machines: {'; '.join(machines)}; planners: {', '.join(solvers)}.")


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def table2_plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    families = family_order(rows)
    methods = sorted({r["method"] for r in rows}, key=_method_order)
    fig, axes = plt.subplots(1, max(len(families), 1), figsize=(4 * max(len(families), 1), 3.6), squeeze=False)
    for ax, f in zip(axes[0], families):
        for m in methods:
            ns = sorted({r["robots"] for r in rows if r["family"] == f and r["method"] == m})
            ys = [summary([r for r in rows if r["family"] == f and r["method"] == m and r["robots"] == n], "success")
                  for n in ns]
            ax.plot(ns, ys, "o-", label=m)
        sizes = sorted({r["robots"] for r in rows if r["family"] == f})
        ax.set_xticks(sizes)                                    # the team sizes run, not a continuous axis
        ax.set(title=f, xlabel="robots", ylim=(-0.02, 1.02), xlim=(sizes[0] - 1.5, sizes[-1] + 1.5))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate S")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    _save(fig, path)


def table3_markdown(rows: list[dict]) -> str:
    """Table III's layout: per method, rows n x (S, T), one column per family."""
    families = [f for f in FAMILIES if any(r["family"] == f for r in rows)]
    out = ["# Table III: scaling to 15-30 robots over 9 shared instructions", "",
           "Success rule: validate_plan's shared-goal rule (robots whose instructions name one object share it; "
           "each within R(k) = eps + j(k) d_safe of a reachable instance, collision-free). " + LEGEND, "",
           _provenance(rows), ""]
    for m in sorted({r["method"] for r in rows}, key=_method_order):
        out += [f"## {m}", "", "| n | metric | " + " | ".join(families) + " |", "|---|---|" + "---|" * len(families)]
        for n in sorted({r["robots"] for r in rows}):
            sel = {f: [r for r in rows if r["method"] == m and r["family"] == f and r["robots"] == n] for f in families}
            for k, (key, label, fmt, _) in enumerate(MAIN[:2]):
                vals = [summary(sel[f], key) for f in families]
                out.append(f"| {n if k == 0 else ''} | {label} | "
                           + " | ".join("-" if math.isnan(v) else fmt.format(v) for v in vals) + " |")
        out.append("")
    return "\n".join(out)


def ablation_markdown(rows: list[dict]) -> str:
    """One row per method (a sampler heuristic off, or the Gaussian kernel), per family and n."""
    out = ["# Ablation: lhd with one part switched off", "", LEGEND, "", _provenance(rows), ""]
    methods = sorted({r["method"] for r in rows}, key=_method_order)
    for f in sorted({r["family"] for r in rows}):
        for n in sorted({r["robots"] for r in rows if r["family"] == f}):
            groups = {m: [r for r in rows if r["method"] == m and r["family"] == f and r["robots"] == n] for m in methods}
            cells = _cells(groups, MAIN)
            out += [f"## {f}, {n} robots", "", "| method | S | T (s) | L (m) | outcomes |", "|---|---|---|---|---|"]
            out += [f"| {m} | " + " | ".join(cells[(m, k)] for k, *_ in MAIN) + f" | {outcome_counts(groups[m])} |"
                    for m in methods if groups[m]]
            out.append("")
    return "\n".join(out)


def table4_markdown(rows: list[dict]) -> str:
    """Table IV's layout: one row per checkpoint and team size, one column per rendering style (S)."""
    from lhd.evaluation.bench.experiments import SHIFTS
    styles = [st for st in SHIFTS if any(r.get("style", "default") == st for r in rows)]
    layouts = len({r["variant"] for r in rows})
    out = ["# Table IV: success rate under visual domain shifts", "",
           f"Unseen random layouts ({layouts}), each rendered in every style; S over all cases "
           "(the lhd-learned@PATH rows name their checkpoint).", "",
           _provenance(rows), "", "| setting | " + " | ".join(styles) + " |", "|---|" + "---|" * len(styles)]
    for m in sorted({r["method"] for r in rows}):
        for n in sorted({r["robots"] for r in rows if r["method"] == m}):
            vals = [summary([r for r in rows if r["method"] == m and r["robots"] == n
                             and r.get("style", "default") == st], "success") for st in styles]
            out.append(f"| {n} robots, {m} | " + " | ".join("-" if math.isnan(v) else f"{v:.2f}" for v in vals) + " |")
    return "\n".join(out)


def robot0_reached(rows: list[dict]) -> float:
    """Share of the rows in which robot 0 (sent to the duplicated object) reached its goal as the
    validator judges it: within eps of a reachable instance, collision-free, within the cutoff."""
    hits = [r.get("outcome") == "ok" and r.get("robot_status", [None])[0] == "reached" for r in rows]
    return float(np.mean(hits)) if hits else math.nan


def _two_places(value):
    """A cell function: value(rows) as x.xx, '-' where there are no rows."""
    return lambda rows: "-" if math.isnan(v := value(rows)) else f"{v:.2f}"


def _method_by_n(rows: list[dict], cell) -> list[str]:
    """A table: one row per method, one column per team size, `cell(rows)` in each."""
    robots = sorted({r["robots"] for r in rows})
    out = ["| method | " + " | ".join(f"N = {n}" for n in robots) + " |", "|---|" + "---|" * len(robots)]
    for m in sorted({r["method"] for r in rows}, key=_method_order):
        out.append(f"| {m} | " + " | ".join(cell([r for r in rows if r["method"] == m and r["robots"] == n])
                                            for n in robots) + " |")
    return out


def reachability_markdown(rows: list[dict]) -> str:
    """The paper's reachability chart as tables: robot 0's share, team success, outcomes, per N."""
    problems = {(r["robots"], r["case"]): r.get("sealed_nearest") for r in rows}
    sealed = sum(1 for v in problems.values() if v)
    return "\n".join([
        "# Reachability: two identical objects, one sealed in a walled pocket", "",
        "Robot 0 is sent to 'the apple' (one apple inside a closed ring of walls, one outside), the other "
        "robots to one distinct object each. Baselines are given the apple nearest robot 0's start; it is "
        f"the sealed one in {sealed} of {len(problems)} problems. Every plan is judged by validate_plan.", "",
        _provenance(rows), "", "## Robot 0 reaches the open apple (share of trials)", "",
        *_method_by_n(rows, _two_places(robot0_reached)), "",
        "## Team success S (every robot reached, collision-free)", "",
        *_method_by_n(rows, _two_places(lambda rr: summary(rr, "success"))), "",
        "## Outcomes (failure statuses counted once per trial)", "", *_method_by_n(rows, outcome_counts)])


def reachability_plot(rows: list[dict], path: Path) -> None:
    """Bars per team size: each method's share of trials in which robot 0 reaches the open apple, and
    (grey) the share in which the nearest apple is the open one, what a nearest-instance planner can reach."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robots = sorted({r["robots"] for r in rows})
    methods = sorted({r["method"] for r in rows}, key=_method_order)
    width = 0.8 / (len(methods) + 1)
    fig, ax = plt.subplots(figsize=(1.5 + 1.6 * len(robots), 3.6))
    for k, m in enumerate(methods):
        ys = [robot0_reached([r for r in rows if r["method"] == m and r["robots"] == n]) for n in robots]
        ax.bar(np.arange(len(robots)) + k * width, ys, width, label=m)
    open_nearest = [1 - np.mean([bool(r.get("sealed_nearest")) for r in rows if r["robots"] == n]) for n in robots]
    ax.bar(np.arange(len(robots)) + len(methods) * width, open_nearest, width, color="0.75",
           label="nearest apple is the open one")
    ax.set_xticks(np.arange(len(robots)) + 0.4 - width / 2, [f"N = {n}" for n in robots])
    ax.set(ylabel="robot 0 reaches the open apple", ylim=(0, 1.05))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(alpha=0.3, axis="y")
    _save(fig, path)


REPORTS = {"table2": table2_markdown, "table3": table3_markdown, "table4": table4_markdown,
           "ablation": ablation_markdown, "reachability": reachability_markdown}
PLOTS = {"reachability": reachability_plot}          # the others: table2_plot (success per family and n)


def write_reports(experiment: str, rows: list[dict], out: Path) -> list[Path]:
    """DIR/EXPERIMENT.md and DIR/EXPERIMENT.png of the rows."""
    if experiment not in REPORTS:
        raise ValueError(f"no report for experiment {experiment!r}")
    md, png = out / f"{experiment}.md", out / f"{experiment}.png"
    atomic_write_text(md, REPORTS[experiment](rows) + "\n")
    PLOTS.get(experiment, table2_plot)(rows, png)
    return [md, png]


def merge(dirs: list[Path], out: Path, experiment: str = "table2") -> tuple[int, int]:
    """Join DIR/EXPERIMENT.jsonl of every dir into out (rows by key, the first seen kept; a key
    with a different result in another dir is counted). Returns (rows, disagreeing keys)."""
    rows: dict[str, dict] = {}
    made: dict[str, tuple] = {}                 # method -> (settings, the dir its first row came from)
    clash = 0
    for d in dirs:
        for key, row in Store(Path(d) / f"{experiment}.jsonl").rows.items():
            if "settings" in row:
                first = made.setdefault(row["method"], (row["settings"], d))
                if first[0] != row["settings"]:
                    raise StoreError(f"{row['method']} rows were made with other settings in {first[1]} "
                                     f"({first[0]}) and {d} ({row['settings']}): merge runs of one set-up")
            if key in rows and rows[key].get("robot_status") != row.get("robot_status"):
                clash += 1
            rows.setdefault(key, row)
    import json
    atomic_write_text(out / f"{experiment}.jsonl", "".join(json.dumps(r) + "\n" for r in rows.values()))
    write_reports(experiment, list(rows.values()), out)
    return len(rows), clash

"""Writing a comparison: ``comparison.csv``, ``comparison.json`` and ``comparison.md`` (the table,
the best scheme per scenario marked, and a verdict computed from the numbers)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from armtrack.compare.schemes import COMPENSATING, SCHEMES
from armtrack.io.folder import OutputFolder

#: the CSV columns, in order
COLUMNS = (
    "robot", "scheme", "scenario", "tuning", "bandwidth", "status", "rms_error", "max_error", "rms_torque",
    "peak_torque", "torque_tv", "saturated", "rms_velocity_error", "diverged", "diverged_at", "note",
)  # fmt: skip
#: two RMS errors closer than this factor are reported as a tie
TIE = 1.1
#: the yardstick, left out of "best" (not realisable)
YARDSTICK = "true_velocity"
FILES = ("comparison.csv", "comparison.json", "comparison.md", "traces.json")


def _num(x: Any) -> Any:
    """JSON-ready: non-finite floats become null (also inside lists and tables)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _num(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_num(v) for v in x]
    return x


def write_csv(rows: Sequence[dict], fh: IO[str]) -> None:
    """``comparison.csv`` into the text file ``fh`` (opened with ``newline=""``)."""
    w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})


def json_text(rows: Sequence[dict], meta: dict) -> str:
    """``comparison.json``: the meta and every row but its trace."""
    clean = [{k: _num(v) for k, v in r.items() if k != "trace"} for r in rows]
    return json.dumps({"meta": meta, "rows": clean}, indent=1, allow_nan=False) + "\n"


def cell(row: dict) -> str:
    """One table cell: the RMS error, or why there is none."""
    status = row["status"]
    if status == "ok":
        return f"{row['rms_error']:.2e}"
    if status == "diverged":
        return f"div. {row['diverged_at']:.2g} s"
    return status


def best_per_scenario(rows: Sequence[dict], robot: str, tuning: str) -> dict[str, str]:
    """scenario → the realisable scheme with the lowest RMS error (``ok`` runs only)."""
    best: dict[str, tuple[float, str]] = {}
    for r in rows:
        if r["robot"] != robot or r["tuning"] != tuning or r["scheme"] == YARDSTICK or r["status"] != "ok":
            continue
        if r["scenario"] not in best or r["rms_error"] < best[r["scenario"]][0]:
            best[r["scenario"]] = (r["rms_error"], r["scheme"])
    return {s: name for s, (_, name) in best.items()}


def table(rows: Sequence[dict], robot: str, tuning: str, schemes: Sequence[str], scenarios: Sequence[str]) -> str:
    """A markdown table of RMS ‖q − q_d‖ (rad): schemes down, scenarios across; best in bold."""
    by = {(r["scheme"], r["scenario"]): r for r in rows if r["robot"] == robot and r["tuning"] == tuning}
    best = best_per_scenario(rows, robot, tuning)
    lines = ["| scheme | " + " | ".join(scenarios) + " |", "|---" * (len(scenarios) + 1) + "|"]
    for name in schemes:
        cells = []
        for s in scenarios:
            r = by.get((name, s))
            text = "" if r is None else cell(r)
            if r is not None and tuning == "tuned" and r["status"] == "ok" and r.get("bandwidth"):
                text += f" (ω={r['bandwidth']:g})"
            cells.append(f"**{text}**" if best.get(s) == name else text)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdict(rows: Sequence[dict], robot: str, tuning: str, scenarios: Sequence[str]) -> list[str]:
    """Sentences computed from the numbers: the winner per scenario, by how much against the
    paper's scheme and against the yardstick, and where the paper's scheme ranks."""
    by = {(r["scheme"], r["scenario"]): r for r in rows if r["robot"] == robot and r["tuning"] == tuning}
    best = best_per_scenario(rows, robot, tuning)
    out = []
    for s in scenarios:
        if s not in best:
            notes = {r["status"] for (_, sc), r in by.items() if sc == s}
            out.append(f"- **{s}**: no scheme completed ({', '.join(sorted(notes))}).")
            continue
        win = by[(best[s], s)]
        ok = sorted(
            (r["rms_error"], n) for (n, sc), r in by.items() if sc == s and r["status"] == "ok" and n != YARDSTICK
        )
        rank = next((i + 1 for i, (_, n) in enumerate(ok) if n == "paper"), None)
        paper = by.get(("paper", s))
        yard = by.get((YARDSTICK, s))
        parts = [f"- **{s}**: best {best[s]} ({win['rms_error']:.2e} rad)"]
        if best[s] != "paper" and paper is not None:
            if paper["status"] == "ok":
                ratio = paper["rms_error"] / win["rms_error"]
                paper_text = f"{paper['rms_error']:.2e}, rank {rank} of {len(ok)}"
                if ratio < TIE:
                    parts.append(f"a tie with the paper's scheme ({paper_text}, within {100 * (TIE - 1):.0f} %)")
                else:
                    parts.append(f"{ratio:.3g}× lower than the paper's scheme ({paper_text})")
            else:
                parts.append(f"the paper's scheme: {cell(paper)}")
        elif best[s] == "paper" and len(ok) > 1:
            ratio = ok[1][0] / win["rms_error"]
            if ratio < TIE:
                parts.append(f"a tie with the next, {ok[1][1]} ({ok[1][0]:.2e}, within {100 * (TIE - 1):.0f} %)")
            else:
                parts.append(f"{ratio:.3g}× lower than the next, {ok[1][1]}")
        if yard is not None and yard["status"] == "ok":
            parts.append(f"the true-velocity yardstick reaches {yard['rms_error']:.2e}")
        failed = sorted(n for (n, sc), r in by.items() if sc == s and r["status"] == "diverged")
        if failed:
            parts.append("diverged: " + ", ".join(failed))
        out.append("; ".join(parts) + ".")
    return out


def against_paper(rows: Sequence[dict], robot: str, tuning: str, scenarios: Sequence[str]) -> list[str]:
    """One sentence per compensating scheme in ``rows`` (:data:`~armtrack.compare.schemes.COMPENSATING`):
    the scenarios where its RMS error is below the paper scheme's by more than :data:`TIE`
    (helps, with the ratio), above it by more (costs), within it (a tie), or where it failed."""
    by = {(r["scheme"], r["scenario"]): r for r in rows if r["robot"] == robot and r["tuning"] == tuning}
    out = []
    for name in dict.fromkeys(r["scheme"] for r in rows):
        if name not in COMPENSATING:
            continue
        helps: list[Any] = []
        costs: list[Any] = []
        ties: list[Any] = []
        failed: list[Any] = []
        for s in scenarios:
            mine, paper = by.get((name, s)), by.get(("paper", s))
            if mine is None or paper is None or paper["status"] != "ok":
                continue
            if mine["status"] != "ok":
                failed.append(f"{s} ({mine['status']})")
                continue
            ratio = mine["rms_error"] / paper["rms_error"]
            (helps if ratio < 1 / TIE else costs if ratio > TIE else ties).append(f"{s} ({ratio:.2g}×)")
        words = [f"helps in {', '.join(helps)}" if helps else "helps nowhere"]
        if costs:
            words.append(f"costs in {', '.join(costs)}")
        if ties:
            words.append(f"ties in {', '.join(ties)}")
        if failed:
            words.append(f"fails in {', '.join(failed)}")
        out.append(f"- `{name}` (its RMS error / the paper's): " + "; ".join(words) + ".")
    return out


def markdown(rows: Sequence[dict], meta: dict) -> str:
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    schemes = list(dict.fromkeys(r["scheme"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    parts = [
        "# armtrack compare",
        "",
        f"RMS of ‖q − q_d‖ (rad) over t ≥ settle time on the evaluation reference. Same bandwidth: every "
        f"observer/filter at ω = {meta['same_bandwidth']:g} rad/s. Tuned: ω from {list(meta['grid'])} rad/s "
        "chosen on the tuning reference (a different motion), then scored here. Bold: the best realisable "
        "scheme per scenario (the true-velocity yardstick excluded). 'div. t s': diverged at t; 'n/a': "
        "the scheme has no continuous-time form; 'refused': a part refused the settings (the CSV's note says why).",
        "",
    ]
    for robot in robots:
        for tuning in ("same_bandwidth", "tuned"):
            parts += [f"## {robot}, {tuning.replace('_', ' ')}", "", table(rows, robot, tuning, schemes, scenarios), ""]
            parts += ["Verdict:", "", *verdict(rows, robot, tuning, scenarios), ""]
            gains = against_paper(rows, robot, tuning, scenarios)
            if gains:
                parts += ["Against the paper's scheme:", "", *gains, ""]
    labels = {t["name"]: t["label"] for t in meta.get("scheme_tables", ())}
    labels = {**{n: s.label for n, s in {**SCHEMES, **COMPENSATING}.items()}, **labels}
    parts += ["## Schemes", ""] + [f"- `{n}`: {labels[n]}" for n in schemes if n in labels]
    return "\n".join(parts) + "\n"


def traces_text(rows: Sequence[dict]) -> str:
    """``traces.json``: ‖q − q_d‖(t) of every scored run (what the error figures draw), one entry per row."""
    keys = ("robot", "scheme", "scenario", "tuning", "status")
    data = [{**{k: r[k] for k in keys}, **_num(r.get("trace", {"t": [], "error": []}))} for r in rows]
    return json.dumps(data, allow_nan=False) + "\n"


def load_rows(out: Path) -> list[dict]:
    """The rows of an earlier comparison in ``out``, with their traces (to redraw the figures)."""
    rows = json.loads((out / FILES[1]).read_text())["rows"]
    traces = json.loads((out / FILES[3]).read_text())
    for r, tr in zip(rows, traces, strict=True):
        r["trace"] = {"t": tr["t"], "error": tr["error"]}
    return rows


def write_all(rows: Sequence[dict], meta: dict, folder: OutputFolder) -> list[Path]:
    """The four files of :data:`FILES`, through the command's output folder (each atomic)."""
    with folder.file(FILES[0], "w") as fh:
        write_csv(rows, fh)
    folder.write_text(FILES[1], json_text(rows, meta))
    folder.write_text(FILES[2], markdown(rows, meta))
    folder.write_text(FILES[3], traces_text(rows))
    return [folder.path / f for f in FILES]

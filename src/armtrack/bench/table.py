"""The results of ``armtrack bench`` as plain-text tables."""

from __future__ import annotations

from typing import Any

from armtrack.study.benchmark import format_rows as sweep_lines


def format_table(results: dict[str, Any]) -> str:
    """The results as plain-text tables (medians; [min–max] where it helps)."""
    m = results["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, numpy {m['numpy']}, "
        f"Pinocchio {m['pinocchio']}",
        "",
        "controller + observer per sample (µs)",
        f"  {'robot':<10} {'form':<7} {'armtrack':>9} {'pinocchio':>10} {'ratio':>6}",
    ]
    for r in results["controller"]:
        lines.append(
            f"  {r['robot']:<10} {r['form']:<7} {r['armtrack_us']:9.1f} {r['pinocchio_us']:10.1f} {r['ratio']:6.2f}"
        )
    lines += [
        "",
        "single sampled run (s); the pre-check is simulate()'s stability check, once per call",
        f"  {'robot':<10} {'plant':<16} {'T (s)':>6} {'armtrack':>9} {'bare':>7} {'ratio_vs_bare':>22} "
        f"{'pre-check':>10} {'ratio with it':>14}",
    ]
    for r in results["single_run"]:
        rng = f"[{r['ratio_vs_bare_min']:.2f}–{r['ratio_vs_bare_max']:.2f}]"
        lines.append(
            f"  {r['robot']:<10} {r.get('plant', 'ideal'):<16} {r['t_final']:6g} {r['armtrack_s']:9.3f} "
            f"{r['bare_s']:7.3f} "
            f"{r['ratio_vs_bare']:6.3f} {rng:>15} {r['stability_check_s']:10.4f} {r['ratio_vs_bare_with_check']:14.3f}"
        )
    lines += ["", "batch (panda, simulate_batch; robot-seconds simulated per wall-clock second)"]
    lines.append(f"  {'N':>5} {'T (s)':>6} {'threads':>7} {'robot-s/s':>10} {'[min–max]':>12} {'× simulate()':>13}")
    for r in results["batch"]:
        rng = f"[{r['robot_seconds_per_second_min']:.0f}–{r['robot_seconds_per_second_max']:.0f}]"
        lines.append(
            f"  {r['n_runs']:5d} {r['t_final']:6g} {r['num_threads']:7d} {r['robot_seconds_per_second']:10.1f} "
            f"{rng:>12} {r['vs_simulate']:13.1f}"
        )
    lines += [
        "",
        "controller torque on n-link planar chains (µs per call)",
        f"  {'n':>3} {'matrix':>8} {'rnea':>8} {'speedup':>8}",
    ]
    for r in results["scaling"]:
        lines.append(f"  {r['n']:3d} {r['matrix_us']:8.1f} {r['rnea_us']:8.1f} {r['speedup']:8.2f}")
    lines += _compiled_table(results)
    lines += sweep_lines(results.get("sweep", []))
    if "online" in results:
        lines += ["", "online Tracker.step latency (µs per sample; back to back, and paced at 1 kHz of wall clock)"]
        lines.append(f"  {'robot':<10} {'':7} {'steps':>7} {'p50':>7} {'p99':>7} {'max':>8} {'goal p99':>9}")
        for r in results["online"]:
            for how, pre in (("b2b", ""), ("paced", "paced_")):
                steps = r["steps"] if how == "b2b" else r["paced_steps"]
                lines.append(
                    f"  {r['robot']:<10} {how:7} {steps:7d} {r[pre + 'p50_us']:7.1f} {r[pre + 'p99_us']:7.1f} "
                    f"{r[pre + 'max_us']:8.1f} {r['goal_p99_us']:9.0f}"
                )
    lines += ["", f"total {results['total_s']:.0f} s"]
    return "\n".join(lines)


def _compiled_table(results: dict[str, Any]) -> list[str]:
    """The compiled-path lines: implementation, floor, continuous, MuJoCo."""
    lines = ["", "sample period implementation and the floor (4 ABA + 2 RNEA per step, in C++, this run)"]
    floor = {r["robot"]: r["floor_us"] for r in results.get("floor", [])}
    if not floor:
        lines.append("  (no compiled extension: floor not measured)")
    for name, us in floor.items():
        lines.append(f"  floor {name:<10} {us:7.2f} µs per step")
    for r in results["single_run"]:
        frac = f"{r['floor_fraction']:.2f}" if "floor_fraction" in r else "-"
        lines.append(
            f"  single {r['robot']:<10} {r.get('plant', 'ideal'):<16} {r.get('implementation', '?'):<9} "
            f"ratio_vs_bare {r['ratio_vs_bare']:.3f} (python path {r.get('python_ratio_vs_bare', float('nan')):.3f}), "
            f"floor fraction {frac}"
        )
    for r in results["batch"]:
        if "floor_fraction" in r:
            lines.append(
                f"  batch N = {r['n_runs']:4d} on {r['num_threads']} threads: {r['robot_seconds_per_second']:.1f} "
                f"robot-s/s, floor {r['floor_robot_seconds_per_second']:.1f}, fraction {r['floor_fraction']:.2f}"
            )
    for r in results.get("continuous", []):
        lines.append(
            f"  continuous {r['robot']} (tol {r['tolerance']:g}, {r['output_dt'] * 1e3:g} ms output): armtrack "
            f"{r['armtrack_s']:.3f} s, bare solve_ivp {r['bare_s']:.3f} s, ratio_vs_bare {r['ratio_vs_bare']:.3f} "
            f"[{r['ratio_vs_bare_min']:.2f}–{r['ratio_vs_bare_max']:.2f}]"
        )
    for r in results.get("parts", []):
        lines.append(
            f"  parts {r['robot']:<10} {r['scheme']:<22} {r['implementation']:<9} {r['compiled_s']:.3f} s, python path "
            f"{r['python_s']:.3f} s, ratio_vs_python {r['ratio_vs_python']:.3f} "
            f"[{r['ratio_vs_python_min']:.2f}–{r['ratio_vs_python_max']:.2f}]"
        )
    for r in results.get("compensation", []):
        lines.append(
            f"  compensation {r['robot']:<10} disturbance observer ({r['implementation']}) "
            f"{r['disturbance_observer_s']:.3f} s, paper scheme {r['paper_s']:.3f} s, ratio_vs_paper "
            f"{r['ratio_vs_paper']:.3f} [{r['ratio_vs_paper_min']:.2f}–{r['ratio_vs_paper_max']:.2f}]"
        )
    for r in results.get("mujoco", []):
        frac = f"{r['floor_fraction']:.2f}" if "floor_fraction" in r else "-"
        lines.append(
            f"  mujoco {r['robot']}: armtrack ({r['implementation']}) {r['armtrack_s']:.3f} s, MuJoCo + Python "
            f"controller {r['mujoco_s']:.3f} s, ratio {r['ratio_vs_mujoco']:.3f} "
            f"[{r['ratio_vs_mujoco_min']:.2f}–{r['ratio_vs_mujoco_max']:.2f}]"
        )
    return lines

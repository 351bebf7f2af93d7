"""Sphinx directives that generate armtrack's reference pages from the code itself.

* ``.. armtrack-cli::`` — every sub-command of ``armtrack``, read from the argparse parsers
  that the console script uses (:func:`armtrack.cli.build_parser`): usage, description, every
  option with its default and choices, and the epilog.
* ``.. armtrack-toml::`` — every section and key of an experiment file, read from the
  experiment schema (:data:`armtrack.experiment.SECTIONS`) and the trajectory families
  (:data:`armtrack.trajectories.spec.FAMILIES`). A key of the schema without a description
  here, or a description of a key the schema does not have, fails the build.
* ``.. armtrack-gallery::`` — the standard figures, produced at build time by running
  ``armtrack paper`` and ``armtrack track`` into the build folder (nothing is committed).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import re
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive
from sphinx.application import Sphinx
from sphinx.errors import ExtensionError

#: meaning of each key of an experiment file: section -> key -> (form, default, meaning)
TOML_KEYS: dict[str, dict[str, tuple[str, str, str]]] = {
    "": {"description": ("string", '""', "free text, copied to summary.json")},
    "robot": {
        "example": ("string", "—", "a named robot: paper_arm or an example-robot-data arm (panda, ur5, kinova, …)"),
        "urdf": ("path", "—", "a URDF file (give exactly one of example, urdf, mjcf)"),
        "mjcf": ("path", "—", "a MuJoCo MJCF file, read by Pinocchio's MJCF parser (CLI: --mjcf)"),
        "srdf": ("path", "none", "SRDF whose default group_state is the reference posture (urdf only)"),
        "package_dirs": ("list of paths", "[]", "folders in which package:// mesh paths are resolved (urdf only)"),
        "lock": (
            "list of joint names, or table joint = value",
            "[] (example: its usual locks)",
            "joints held fixed (a reduced model); names are held at 0, a table gives the value in rad or m",
        ),
        "keep": ("list of joint names", "[]", "joints of a named robot's usual locks to keep moving (CLI: --keep)"),
        "name": ("string", "the file's robot name", "the robot's name in outputs (urdf/mjcf only)"),
    },
    "trajectory": {
        "family": ("string", "—", "the reference family; its keys are listed below and go in the same table"),
    },
    "gains": {
        "Lambda1": ("number, list, matrix or 'a;b;…'", "2", "Λ1 of eq. (11), 1/s"),
        "K1": ("number, list, matrix, 'a;b;…' or 'mdiag:S'", "30", "K1 of eq. (14), N·m·s/rad; mdiag:S: S·diag M(q0)"),
        "L_d": ("number, list, matrix or 'a;b;…'", "30", "L_d of eq. (15), 1/s"),
    },
    "initial_state": {
        "q0": ("'reference', 'neutral', 'offset:X' or values", "'reference'", "initial configuration (rad, m)"),
        "v0": ("'zero', 'reference' or values", "'zero'", "initial velocity (rad/s, m/s)"),
        "q_hat0": (
            "'q0', 'reference', 'neutral', 'offset:X' or values",
            "'q0'",
            "initial observer estimate (rad, m)",
        ),
    },
    "simulation": {
        "mode": ("'continuous' or 'sampled'", "'continuous'", "closed-loop model: ODE (DOP853) or zero-order hold"),
        "rate": (
            "number",
            "1000",
            "sampling rate in sampled mode, Hz (any; t_final ends on the nearest sample period). trajectory.csv "
            "is written every 0.01 s, or, when the period does not divide 0.01 s (125, 250, 1236 Hz), every m-th "
            "sample with m periods nearest to 0.01 s; summary.json's settings.simulation.csv_dt gives the spacing",
        ),
        "t_final": ("number", "10", "duration, s"),
        "settle_time": ("number", "min(5, t_final/2)", "the metrics are taken over t ≥ settle_time, s"),
        "discretization": ("'euler' or 'exact'", "'euler'", "the observer's discrete rule in sampled mode"),
        "substeps": (
            "integer ≥ 1",
            "1",
            "RK4 steps of the plant per sample in sampled mode (CLI: --substeps); raise it when the plant's "
            "friction is too stiff for one step (the refusal names the number)",
        ),
    },
    "output": {
        "dir": ("path", "armtrack-out/<robot>", "output folder"),
        "format": ("'png', 'pdf' or 'svg'", "'png'", "file format of the figures (CLI: --format)"),
    },
}

#: the parameters of each registered controller, observer and plant: (role, type) -> key ->
#: (unit, meaning). The second unit in parentheses is a prismatic joint's. A registered
#: parameter without an entry, or an entry for a parameter no constructor has, fails the build
#: (so the page follows the registry); the kinds and defaults are read from the constructors.
PER_JOINT = "one number or one per joint"
COMPONENT_KEYS: dict[tuple[str, str], dict[str, tuple[str, str]]] = {
    ("controller", "backstepping"): {
        "Lambda1": ("1/s", "Λ1 of eq. (11), q̇_r = q̇_d − Λ1 z1"),
        "K1": ("N·m·s/rad (N·s/m)", "K1 of eq. (14); 'mdiag:S' = S·diag M(q0)"),
        "form": ("—", "how eq. (14) is computed: 'auto', 'matrix' (CRBA + Coriolis matrix + gravity) or 'rnea' (two RNEA calls)"),
    },
    ("controller", "friction_feedforward"): {
        "Lambda1": ("1/s", "Λ1 of eq. (11)"),
        "K1": ("N·m·s/rad (N·s/m)", "K1 of eq. (14); 'mdiag:S' = S·diag M(q0)"),
        "damping": ("N·m·s/rad (N·s/m)", f"b fed forward as b q̇_d (default: the model's URDF), {PER_JOINT}"),
        "friction": ("N·m (N)", f"f_c fed forward as f_c tanh(q̇_d/v_s) (default: the model's URDF), {PER_JOINT}"),
        "friction_velocity": ("rad/s (m/s)", "v_s of the smooth Coulomb law"),
    },
    ("controller", "disturbance_observer"): {
        "Lambda1": ("1/s", "Λ1 of eq. (11)"),
        "K1": ("N·m·s/rad (N·s/m)", "K1 of eq. (14); 'mdiag:S' = S·diag M(q0)"),
        "bandwidth": ("1/s", "ω_d of both stages of the residual (keep it below the observer's L_d)"),
        "compensate": ("—", "subtract the second stage r₂ from eq. (14) (false: detection only)"),
        "deadband": ("N·m (N)", "the torque subtracts r₂ only beyond this band"),
        "threshold": (
            "N·m (N), or —",
            f"collision threshold on |r₁|, {PER_JOINT}; with noise_covariance one bound on rᵀ Σ⁻¹ r; "
            "none: no detection",
        ),
        "detect_after": ("s", "no alarm before this time (the residual's start-up)"),
        "fade_in": ("s", "the compensation fades in over this time (0: at once)"),
        "noise_covariance": ("(N·m)²", "Σ of r₁ in normal tracking, rows (nv × nv): whitened detection"),
    },
    ("controller", "integral_backstepping"): {
        "Lambda1": ("1/s", "Λ1 of eq. (11)"),
        "K1": ("N·m·s/rad (N·s/m)", "K1 of eq. (14); 'mdiag:S' = S·diag M(q0)"),
        "Lambda_I": ("1/s²", "integral gain: q̇_r = q̇_d − Λ1 z1 − Λ_I ∫z1"),
        "limits": ("N·m (N)", f"torque limits for the anti-windup (conditional integration), {PER_JOINT}"),
    },
    ("controller", "adaptive_backstepping"): {
        "Lambda1": ("1/s", "Λ1 of eq. (11)"),
        "K1": ("N·m·s/rad (N·s/m)", "K1 of eq. (14); 'mdiag:S' = S·diag M(q0)"),
        "gamma": ("—", "adaptation rate of the inertial parameters"),
        "friction": ("—", "adapt viscous and Coulomb friction too"),
        "friction_velocity": ("rad/s (m/s)", "v_s of the smooth Coulomb law in the friction columns"),
        "leakage": ("1/s", "σ-modification: the update leaks towards the model's parameters at this rate"),
    },
    ("controller", "computed_torque"): {
        "K_p": ("1/s²", "position gain of M(q)(q̈_d − K_d ė − K_p z1) + C q̂̇ + G"),
        "K_d": ("1/s", "velocity gain; K_p = ω², K_d = 2ω: critically damped at −ω"),
    },
    ("controller", "pd_gravity"): {
        "K_p": ("N·m/rad (N/m)", "position gain of −K_p z1 − K_d (q̂̇ − q̇_d) + G(q)"),
        "K_d": ("N·m·s/rad (N·s/m)", "velocity gain"),
    },
    ("controller", "slotine_li"): {
        "Lambda": ("1/s", "Λ of the sliding variable s = q̂̇ − q̇_d + Λ z1"),
        "K_D": ("N·m·s/rad (N·s/m)", "the damping K_D of M q̈_r + C q̇_r + G − K_D s"),
    },
    ("observer", "linear"): {
        "L_d": ("1/s", "L_d of eq. (15)"),
        "discretization": ("—", "the sampled rule: 'euler' or 'exact' (default: [simulation] discretization)"),
    },
    ("observer", "dirty_derivative"): {"bandwidth": ("1/s", "B of the filter B/(s + B)")},
    ("observer", "model_based"): {
        "L_p": ("1/s", "position-error injection; L_p = 2ω with L_v = ω² puts both poles at −ω"),
        "L_v": ("1/s²", "velocity-error injection"),
    },
    ("observer", "backward_difference"): {"rate": ("Hz", "the sampling rate (default: the run's rate)")},
    ("observer", "kalman"): {
        "rate": ("Hz", "the sampling rate (default: the run's rate)"),
        "bandwidth": ("rad/s", "ω: the error poles' radius, q_a = ω⁴ R h (instead of accel_density)"),
        "accel_density": ("rad²/s³ (m²/s³)", f"q_a of the white-noise-acceleration model, {PER_JOINT}"),
        "measurement_variance": ("rad² (m²)", f"R, the variance of a measured position, {PER_JOINT}"),
    },
    ("observer", "true_velocity"): {},
    ("observer", "high_gain"): {
        "epsilon": ("s", "ε: the bandwidth is 1/ε"),
        "alpha": ("—", "(α1, α2) > 0 of s² + α1 s + α2 (Hurwitz)"),
    },
    ("plant", "pinocchio"): {
        "damping": ("N·m·s/rad (N·s/m)", f"viscous damping b, {PER_JOINT}"),
        "friction": ("N·m (N)", f"Coulomb friction f_c of f_c tanh(q̇/v_s), {PER_JOINT}"),
        "friction_velocity": ("rad/s (m/s)", "v_s of the smooth Coulomb law"),
        "armature": ("kg·m² (kg)", f"rotor inertia added to the diagonal of M, {PER_JOINT}"),
        "disturbance": ("N·m (N)", f"a constant external torque τ_ext, {PER_JOINT}"),
        "pulses": ("s, s, —, N·m (N)", "external torque pulses: rows [start, duration, joint, torque]"),
    },
    ("plant", "ideal"): {},
    ("sensor", "encoder"): {
        "bits": ("bits", "encoder resolution 2π/2^bits per revolution (give one of bits, counts_per_rev, resolution)"),
        "counts_per_rev": ("counts", "counts per revolution (over the travel of a prismatic joint)"),
        "resolution": ("rad (m)", f"the quantisation step, {PER_JOINT}"),
        "noise": ("rad (m)", f"standard deviation of white measurement noise, {PER_JOINT}"),
        "delay": ("samples", "measurement delay"),
        "seed": ("—", "seed of the noise"),
    },
    ("actuator", "actuator"): {
        "limits": ("N·m (N)", f"torque saturation: 'urdf' (the URDF's effort limits), 'none', or {PER_JOINT}"),
        "rate_limit": ("N·m/s (N/s)", f"largest change of torque per second, {PER_JOINT}"),
        "delay": ("samples", "command delay"),
    },
    ("plant", "mujoco"): {
        "damping": ("N·m·s/rad (N·s/m)", f"MuJoCo's joint damping, {PER_JOINT}"),
        "friction": ("N·m (N)", f"MuJoCo's frictionloss (dry friction), {PER_JOINT}"),
        "armature": ("kg·m² (kg)", f"MuJoCo's joint armature, {PER_JOINT}"),
        "disturbance": ("N·m (N)", f"a constant external torque, {PER_JOINT}"),
        "integrator": ("—", "MuJoCo's integrator: 'rk4', 'euler', 'implicit' or 'implicitfast'"),
        "contacts": ("—", "simulate contacts (off: the arm moves through itself, as in the Pinocchio plant)"),
        "joint_limits": ("—", "MuJoCo's joint-limit constraints"),
        "check_states": ("states", "random states at which M, the bias forces and damping are compared with Pinocchio's"),
        "seed": ("—", "seed of those states"),
        "tolerance": ("—", "largest relative difference accepted in that comparison"),
    },
}
#: what a default of None means, per parameter name
NONE_DEFAULTS = {
    "damping": "the URDF's <dynamics damping>",
    "friction": "the URDF's <dynamics friction>",
    "armature": "0",
    "disturbance": "none",
}

#: captions of the gallery's figures, by file name
CAPTIONS = {
    "fig1": "Case 1 (q_d = 1.25 − 1.25 e^(−t)): joint trajectories, one panel per joint, desired dotted.",
    "fig2": "Case 1: velocity estimation error q̇ − q̂̇, its transient and the whole run on a log scale.",
    "fig3": "Case 2 (q_d = sin t): joint trajectories.",
    "fig4": "Case 2: velocity estimation error.",
    "case1_error_norm": "Case 1: ‖z1‖ on a log scale; its slope is the convergence rate the table prints.",
    "case1_torque": "Case 1: applied torque per joint.",
    "case2_error_norm": "Case 2: ‖z1‖ on a log scale.",
    "case2_torque": "Case 2: applied torque per joint.",
    "tracking": "Panda, sinusoid about the reference posture: one panel per joint, desired dotted.",
    "errors": "Panda: ‖z1‖ and |q̇_j − q̂̇_j| on log scales (slopes: the convergence rates).",
    "torque": "Panda: applied torque τ per joint.",
}


# ---------------------------------------------------------------------- CLI
class CliDirective(Directive):
    """Render every ``armtrack`` sub-command from its argparse parser."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from armtrack.cli import build_parser

        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        helps = {choice.dest: choice.help for choice in sub._choices_actions}
        out: list[nodes.Node] = [_literal(parser.format_help())]
        for name, command in sub.choices.items():
            section = _section(f"armtrack {name}", f"cli-{name}", self.state.document)
            if helps.get(name):
                section += nodes.paragraph(text=helps[name][:1].upper() + helps[name][1:] + ".")
            section += _literal(command.format_usage().strip())
            if command.description:
                section += nodes.paragraph(text=command.description)
            section += _options(command)
            if command.epilog:
                section += _literal(command.epilog)
            out.append(section)
        return out


def _options(parser: argparse.ArgumentParser) -> nodes.Node:
    items = nodes.definition_list()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        if action.option_strings:
            metavar = "" if action.nargs == 0 else " " + (action.metavar or action.dest.upper())
            term = ", ".join(s + metavar for s in action.option_strings)
        else:
            term = action.metavar or action.dest
        text = action.help or ""
        if action.choices is not None:
            text += f" Choices: {', '.join(map(str, action.choices))}."
        if action.required:
            text += " Required."
        item = nodes.definition_list_item()
        item += nodes.term(text=term)
        item += nodes.definition("", nodes.paragraph(text=text.strip()))
        items += item
    return items


# ---------------------------------------------------------------------- TOML
class TomlDirective(Directive):
    """Render every section and key of an experiment file from the schema."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        from armtrack import experiment
        from armtrack.trajectories.spec import FAMILIES

        schema = {"": tuple(experiment.TOP_LEVEL_KEYS), **{k: tuple(v) for k, v in experiment.SECTIONS.items()}}
        components = {k for k, keys in schema.items() if k and not keys}  # keys depend on the component
        _check_documented({k: v for k, v in schema.items() if k not in components})
        out: list[nodes.Node] = []
        for section in sorted(components, key=list(schema).index):
            out.append(self._component(section))
        for section, keys in schema.items():
            if section in components:
                continue
            title = "top level" if section == "" else f"[{section}]"
            node = _section(title, f"toml-{section or 'top-level'}", self.state.document)
            node += _table(["key", "form", "default", "meaning"], [[k, *TOML_KEYS[section][k]] for k in keys])
            if section == "trajectory":
                for family in FAMILIES.values():
                    sub = _section(f'family = "{family.name}"', f"toml-family-{family.name}", self.state.document)
                    sub += nodes.paragraph(text=family.summary)
                    if family.keys:
                        sub += _table(["key", "meaning"], [[k, v] for k, v in family.keys.items()])
                    else:
                        sub += nodes.paragraph(text="No keys.")
                    node += sub
            out.append(node)
        return out


    def _component(self, section: str) -> nodes.section:
        """``[controller]``, ``[observer]``, ``[plant]``, ``[sensor]``, ``[actuator]``: one table per
        ``type``, from the registry (the kinds the parts declare); ``[model]``: its keys, from
        :mod:`armtrack.parts.build`."""
        from armtrack.parts import build, registry

        node = _section(f"[{section}]", f"toml-{section}", self.state.document)
        reg = registry.REGISTRIES
        if section in reg:
            default = build.DEFAULT_TYPES.get(section)
            node += nodes.paragraph(text=f"type = one of {', '.join(reg[section].names)} (default {default}); "
                                    "the other keys are the chosen type's parameters:")  # fmt: skip
            for name in reg[section].names:
                sub = _section(f'[{section}] type = "{name}"', f"toml-{section}-{name}", self.state.document)
                sub += nodes.paragraph(text=_first_line(reg[section].load(name)))
                rows = _component_rows(section, name, reg[section])
                head = ["key", "kind", "default", "unit", "meaning"]
                sub += _table(head, rows) if rows else nodes.paragraph(text="No keys.")
                node += sub
        else:
            node += nodes.paragraph(text=f"Keys: {', '.join(build.MODEL_KEYS)} (see armtrack.parts.build).")
        return node


def _component_rows(role: str, name: str, registry) -> list[list[str]]:
    """key, kind, default (a value, with its unit), unit, meaning of each parameter of ``name``;
    the build fails when :data:`COMPONENT_KEYS` and the constructor disagree."""
    params = registry.parameters(name)
    documented = COMPONENT_KEYS.get((role, name))
    if documented is None or set(documented) != set(params):
        raise ExtensionError(
            f"[{role}] type = {name!r}: the constructor takes {sorted(params)}, docs/_ext/armtrack_docs.py's "
            f"COMPONENT_KEYS describes {sorted(documented or ())}; update COMPONENT_KEYS"
        )
    values = _real_defaults(registry.load(name))
    rows = []
    for key, par in params.items():
        unit, meaning = documented[key]
        rows.append([key, par.kind.value, _default_text(key, par, values, unit), unit, meaning])
    return rows


def _real_defaults(cls: type) -> dict[str, object]:
    """The constructor's default values as objects (not the source text that autodoc's
    preserved defaults put into the signature, e.g. ``PAPER_K1``)."""
    init = cls.__init__
    code = init.__code__
    names = code.co_varnames[: code.co_argcount]
    out = dict(zip(names[len(names) - len(init.__defaults__ or ()) :], init.__defaults__ or (), strict=True))
    out.update(init.__kwdefaults__ or {})
    return out


def _default_text(key: str, par, values: dict[str, object], unit: str) -> str:
    if par.required:
        return "required" if key != "rate" else "the run's rate"
    value = values.get(key, par.default)
    if value is None:
        return NONE_DEFAULTS.get(key, "none")
    if isinstance(value, bool) or isinstance(value, str):
        return repr(value) if isinstance(value, str) else str(value).lower()
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:g}" for v in value) + ")"
    text = f"{float(value):.6g}"
    first = unit.split(" (")[0]
    return text if first in ("—", "states") else f"{text} {first}"


def _first_line(cls: type) -> str:
    import inspect

    doc = inspect.getdoc(cls) or cls.__name__
    return f"{cls.__name__}: " + doc.split("\n\n")[0].replace("\n", " ")


def _check_documented(schema: dict[str, tuple[str, ...]]) -> None:
    missing = [f"[{s}] {k}" for s, keys in schema.items() for k in keys if k not in TOML_KEYS.get(s, {})]
    stale = [f"[{s}] {k}" for s, keys in TOML_KEYS.items() for k in keys if k not in schema.get(s, ())]
    if missing or stale:
        raise ExtensionError(
            f"the TOML reference and the experiment schema differ: undocumented keys {missing}, "
            f"documented keys the schema does not have {stale}; update TOML_KEYS in docs/_ext/armtrack_docs.py"
        )


# ---------------------------------------------------------------------- gallery
def build_gallery(app: Sphinx) -> None:
    """Run the commands whose figures the gallery shows, into ``<build>/_gallery``."""
    if app.builder.format != "html":
        return
    from armtrack.cli import main

    root = Path(app.outdir) / "_gallery"
    panda = "sinusoid:amplitude=0.2,frequency=0.25"
    commands = [
        ["paper", "--out", str(root / "paper"), "--force"],
        ["track", "--robot", "panda", "--trajectory", panda, "--q0", "offset:0.05", "--t-final", "6",
         "--out", str(root / "panda"), "--force"],
    ]  # fmt: skip
    for argv in commands:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
            code = main(["-q", *argv])
        if code != 0:
            raise ExtensionError(f"gallery: armtrack {' '.join(argv)} exited {code}: {err.getvalue()}")
    app.env.armtrack_gallery = root  # type: ignore[attr-defined]


class GalleryDirective(Directive):
    """Show the PNGs written by :func:`build_gallery` (``armtrack-gallery:: paper``)."""

    required_arguments = 1
    has_content = False

    def run(self) -> list[nodes.Node]:
        env = self.state.document.settings.env
        root = getattr(env, "armtrack_gallery", None)
        folder = self.arguments[0]
        if root is None:  # a non-HTML builder: nothing drawn
            return [nodes.paragraph(text="The gallery is drawn by the HTML build.")]
        pngs = sorted((Path(root) / folder).glob("*.png"))
        if not pngs:
            raise self.error(f"gallery: no figures in {folder}")
        depth = env.docname.count("/")
        html = []
        for png in pngs:
            src = "../" * depth + f"_gallery/{folder}/{png.name}"
            caption = CAPTIONS.get(png.stem, png.name)
            html.append(
                f'<figure class="armtrack-figure"><a href="{src}"><img src="{src}" alt="{png.name}" '
                f'style="max-width:100%"></a><figcaption><code>{png.name}</code> — {caption}</figcaption></figure>'
            )
        return [nodes.raw("", "\n".join(html), format="html")]


# ---------------------------------------------------------------------- helpers
def _section(title: str, ident: str, document) -> nodes.section:
    section = nodes.section(ids=[nodes.make_id(ident)], names=[nodes.fully_normalize_name(title)])
    section += nodes.title(text=title)
    document.note_implicit_target(section)
    return section


def _literal(text: str) -> nodes.literal_block:
    return nodes.literal_block(text=text.rstrip(), language="text")


def _table(head: list[str], rows: list[list[str]]) -> nodes.table:
    table = nodes.table()
    group = nodes.tgroup(cols=len(head))
    table += group
    for _ in head:
        group += nodes.colspec(colwidth=1)
    thead, tbody = nodes.thead(), nodes.tbody()
    group += thead
    group += tbody
    for cells, parent in [(head, thead), *((r, tbody) for r in rows)]:
        row = nodes.row()
        for i, text in enumerate(cells):
            entry = nodes.entry()
            entry += nodes.paragraph("", "", nodes.literal(text=text) if i == 0 else nodes.Text(text))
            row += entry
        parent += row
    return table


#: the API pages: title of each subpackage's page (a new subpackage gets its name as title)
API_TITLES = {
    "core": "Robot, reference, gains, errors and plotting",
    "io": "Files: formats, provenance, outputs, tables, TOML",
    "models": "Robot files and models",
    "trajectories": "Reference trajectories",
    "parts": "The parts of the loop: registry and building",
    "sensors": "Sensors",
    "observers": "Velocity observers",
    "controllers": "Controllers",
    "actuators": "Actuators",
    "plants": "Plants",
    "simulation": "Closed-loop simulation and batches",
    "analysis": "Stability analysis",
    "experiment": "Experiments",
    "viz": "Viewer",
    "online": "Online control",
    "compare": "Comparing velocity sources",
    "study": "Parameter studies (sweeps)",
    "drive": "Driving a robot",
    "bench": "Benchmarks",
    "identify": "identify",
    "cli": "The command's Python side",
}


def generate_api_pages(app: Sphinx) -> None:
    """Write ``api/<subpackage>.rst`` (an ``automodule`` per public module, found by walking
    the package) and ``api/index.rst``; a file is rewritten only when its text changes. New
    modules therefore appear in the API reference without anyone editing a page."""
    import pkgutil

    import armtrack

    groups: dict[str, list[str]] = {"core": ["armtrack"]}
    for info in pkgutil.walk_packages(armtrack.__path__, "armtrack."):
        parts = info.name.split(".")
        if any(part.startswith("_") for part in parts):
            continue
        key = parts[1] if (len(parts) > 2 or info.ispkg) else "core"
        if key == "parts" and (len(parts) > 3 or (len(parts) == 3 and info.ispkg)):
            key = parts[2]  # one page per kind of part: sensors, observers, controllers, …
        groups.setdefault(key, []).append(info.name)
    folder = Path(app.srcdir) / "api"
    folder.mkdir(exist_ok=True)
    order = [k for k in API_TITLES if k in groups] + sorted(k for k in groups if k not in API_TITLES)
    for key in order:
        title = API_TITLES.get(key, key)
        lines = [title, "=" * len(title), ""]
        for name in groups[key]:
            is_package = hasattr(importlib.import_module(name), "__path__")
            lines.append(f".. automodule:: {name}")
            if not is_package:
                lines += ["   :members:", "   :show-inheritance:", "   :ignore-module-all:"]
            lines.append("")
        _write_if_changed(folder / f"{key}.rst", "\n".join(lines))
    index = [
        "API reference", "=============", "",
        "Generated from the docstrings. Each subpackage re-exports its public names (e.g.",
        "``from armtrack.parts.observers import LinearVelocityObserver``); they are documented once, in the",
        "module that defines them.", "", ".. toctree::", "   :maxdepth: 2", "", *(f"   {k}" for k in order), "",
    ]  # fmt: skip
    _write_if_changed(folder / "index.rst", "\n".join(index))


def _write_if_changed(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


_LITERAL = re.compile(r"(``.+?``|`[^`]+`)")


def escape_bars(app, what, name, obj, options, lines: list[str]) -> None:
    """Docstrings write norms and absolute values as |x| and ‖x‖; reStructuredText would read
    ``|x|`` as a substitution. Escape the bars outside inline literals and roles."""
    for k, line in enumerate(lines):
        if "|" in line:
            parts = _LITERAL.split(line)
            lines[k] = "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))


def setup(app: Sphinx) -> dict[str, object]:
    app.add_directive("armtrack-cli", CliDirective)
    app.add_directive("armtrack-toml", TomlDirective)
    app.add_directive("armtrack-gallery", GalleryDirective)
    app.connect("autodoc-process-docstring", escape_bars)
    app.connect("builder-inited", generate_api_pages)
    app.connect("builder-inited", build_gallery)
    return {"parallel_read_safe": False, "version": "1"}

"""The files of an identification folder and the lines ``armtrack identify`` prints.

``DIR/identified.urdf``
    the input URDF with every moving link's ``<inertial>`` and every moving joint's
    ``<dynamics damping friction>`` replaced (:mod:`armtrack.identify.urdf`); it loads in
    armtrack (``Robot.from_urdf``, with all its checks) and in plain Pinocchio;
``DIR/identified.xml`` (instead, for a robot loaded from MJCF)
    the input MJCF with every moving body's ``<inertial>`` and every moving joint's
    ``damping``, ``frictionloss`` and ``armature`` replaced (:mod:`armtrack.identify.mjcf`); it
    loads in MuJoCo and in armtrack (``Robot.from_mjcf``);
``DIR/identification.json``
    the robot (file, SHA-256, locked joints, joints), per joint ``damping``, ``friction``,
    ``armature`` (URDF has no element for it) and ``offset``, the friction law and its v_s, every
    base parameter (its combination of standard parameters, value, σ, nominal value), rank,
    condition number, method, consistency (per link: own mass, smallest pseudo-inertia
    eigenvalue; the solver), the filter of each log, the residual RMS per joint, the
    validation errors, timings and provenance;
``DIR/torque_validation.png`` (with ``--validate``; else ``torque_fit.png`` on the fit's own samples)
    measured against predicted torque per joint, the nominal model dashed;
``DIR/parameters.png``
    the base parameters with ±2σ bars beside their nominal values.

Nothing is replaced without ``overwrite``; the folder is checked before any work.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from armtrack.identify.result import Identification, Validation
from armtrack.identify.urdf import write_identified_urdf
from armtrack.io import outputs as _outputs
from armtrack.io import provenance
from armtrack.io.formats import dumps
from armtrack.models.friction import LAW_GENERAL
from armtrack.models.identified import FORMAT, IDENTIFICATION_JSON, IDENTIFIED_MJCF, IDENTIFIED_URDF

#: the figures of an identification folder, by stem
FIGURES = ("torque_validation", "torque_fit", "parameters")


def output_files(fmt: str = "png", validated: bool = True, mjcf: bool = False) -> tuple[str, ...]:
    """The names ``armtrack identify`` writes into its folder (``mjcf``: the robot came from MJCF)."""
    torque = "torque_validation" if validated else "torque_fit"
    model = IDENTIFIED_MJCF if mjcf else IDENTIFIED_URDF
    return (model, IDENTIFICATION_JSON, f"{torque}.{fmt}", f"parameters.{fmt}")


def _all_files(fmt: str) -> list[str]:
    return sorted({*output_files(fmt, True), *output_files(fmt, False), IDENTIFIED_MJCF})


def check_outputs(out: str | Path, *, overwrite: bool, fmt: str = "png") -> Path:
    """Refuse before any work (the checks of :func:`armtrack.io.outputs.check_output_folder`;
    nothing is created): a folder that cannot be written, links, or existing files without
    ``overwrite``."""
    return _outputs.check_output_folder(out, files=_all_files(fmt), overwrite=overwrite)


def open_outputs(out: str | Path, *, overwrite: bool, fmt: str = "png") -> _outputs.OutputFolder:
    """The folder checked (:func:`check_outputs`), created, opened and locked for the caller's
    life (``with open_outputs(out, overwrite=force) as folder:``); give it to :func:`write`."""
    return _outputs.output_folder(out, files=_all_files(fmt), overwrite=overwrite)


def to_dict(ident: Identification, validation: Validation | None = None) -> dict[str, Any]:
    """identification.json's content (see the module)."""
    robot, reg, base = ident.robot, ident.regressor, ident.base
    terms = ident.joint_terms()
    sigma, nominal = ident.sigma, ident.beta_nominal
    params = [
        {
            "name": base.label(i),
            "combination": base.combination(i),
            "unit": reg.unit(base.label(i)),
            "value": float(ident.beta[i]),
            "sigma": float(sigma[i]),
            "nominal": float(nominal[i]),
        }
        for i in range(base.rank)
    ]
    c = ident.consistency
    source = _source(robot)
    kind = "urdf" if robot.urdf_path is not None else "mjcf"
    return {
        "format": FORMAT,
        "robot": {
            "name": robot.name,
            kind: str(source),
            f"{kind}_sha256": provenance.file_sha256(source),
            "locked": dict(robot.locked),
            "joint_names": list(robot.joint_names),
            "links": list(reg.body_links),
        },
        f"identified_{kind}": IDENTIFIED_URDF if kind == "urdf" else IDENTIFIED_MJCF,
        "method": ident.settings.method,
        "model_terms": list(reg.terms.joint_terms),
        "joints": {j: {k: float(terms[k][i]) for k in terms} for i, j in enumerate(robot.joint_names)},
        "friction_model": _friction_model(ident),
        "links": _links(ident),
        "consistency": {"ok": c.ok, "solver": c.solver, "margin": ident.settings.margin},
        "standard_parameters": {n: float(x) for n, x in zip(reg.names, ident.pi, strict=True)},
        "rank": base.rank,
        "parameters": reg.p,
        "base_parameters": params,
        "condition_number": ident.condition,
        "fit_rows": {  # a joint's equation at a sample is fitted only where that joint moves this fast
            "min_velocity": ident.settings.min_velocity,
            "thresholds_rad_s": ident.row_thresholds,  # per log, per joint
            "derivation": [f.get("min_velocity_auto") for f in ident.filters],  # what "auto" takes, per log
            "used": ident.rows_used,
            "total": int(ident.residual.size),
        },
        "logs": ident.sources,
        "filter": ident.filters,
        "residual_rms": dict(zip(robot.joint_names, ident.residual_rms().tolist(), strict=True)),
        "weights": dict(zip(robot.joint_names, ident.weights.tolist(), strict=True)),
        "validation": None if validation is None else validation.to_dict(),
        "timings_s": ident.timings,
        provenance.KEY: provenance.provenance(source),
    }


def _links(ident: Identification) -> dict[str, Any]:
    """Each moving link's own mass, centre of mass and smallest pseudo-inertia eigenvalue."""
    own, c = ident.own_links(), ident.consistency
    return {
        link: {
            "mass": float(own[b, 0]),
            "com": (own[b, 1:4] / own[b, 0]).tolist() if own[b, 0] > 0 else None,
            "min_pseudo_inertia_eigenvalue": c.min_eigenvalue[b],
        }
        for b, link in enumerate(ident.regressor.body_links)
    }


def _source(robot) -> Path:
    """The robot's own file: its URDF, else its MJCF."""
    return Path(robot.urdf_path if robot.urdf_path is not None else robot.mjcf_path)


def identified_text(ident: Identification) -> tuple[str, str]:
    """(file name, text) of the identified model: the robot's URDF or MJCF with the identified
    inertias and joint terms written in."""
    robot = ident.robot
    text = _source(robot).read_text(encoding="utf-8-sig")
    terms = ident.joint_terms()
    own = dict(zip(ident.regressor.body_links, ident.own_links(), strict=True))
    if robot.urdf_path is not None:
        dynamics = {
            j: (float(terms["damping"][i]), float(terms["friction"][i])) for i, j in enumerate(robot.joint_names)
        }
        return IDENTIFIED_URDF, write_identified_urdf(text, own, dynamics)
    from armtrack.identify.mjcf import joint_positions, write_identified_mjcf

    offsets = joint_positions(_source(robot), robot.joint_names)
    bodies = {
        link: (own[link], offsets[j]) for link, j in zip(ident.regressor.body_links, robot.joint_names, strict=True)
    }
    joints = {
        j: (float(terms["damping"][i]), float(terms["friction"][i]), float(terms["armature"][i]))
        for i, j in enumerate(robot.joint_names)
    }
    return IDENTIFIED_MJCF, write_identified_mjcf(text, bodies, joints)


def write(ident: Identification, out: str | Path | _outputs.OutputFolder, *, validation: Validation | None = None,
          overwrite: bool = False, fmt: str = "png", figures: bool = True) -> list[str]:  # fmt: skip
    """Write the folder's files (see the module; ``figures=False``: the URDF and the JSON only)
    through the output policy (atomic, never through a link, the folder locked; ``out`` a path
    or a folder from :func:`open_outputs`); returns their names. The files take their names
    together, or none does."""
    import contextlib

    from armtrack.identify import figures as figures_module
    from armtrack.plotting import write_figure

    model_name, model_text = identified_text(ident)
    names = list(output_files(fmt, validation is not None, mjcf=model_name == IDENTIFIED_MJCF))
    opened: contextlib.AbstractContextManager[_outputs.OutputFolder]
    if isinstance(out, _outputs.OutputFolder):
        opened = contextlib.nullcontext(out)
    else:
        opened = open_outputs(out, overwrite=overwrite, fmt=fmt)
    with opened as folder, folder.transaction():
        folder.write_text(model_name, model_text)
        folder.write_text(IDENTIFICATION_JSON, dumps(to_dict(ident, validation), indent=2) + "\n")
        if not figures:
            return names[:2]
        for name, fig in ((names[2], figures_module.torque_figure(ident, validation)),
                          (names[3], figures_module.parameter_figure(ident))):  # fmt: skip
            with folder.file(name) as fh:
                write_figure(fig, fh, fmt)
    return names


def _friction_model(ident: Identification) -> dict:
    """The friction law: its formula, v_s, T and σ (one value, or one per joint), the search's record."""
    law = ident.friction_model().to_dict()
    return {
        "law": LAW_GENERAL,
        "velocity_scale": law["velocity_scale"],
        "lead": law.get("lead", 0.0),
        "shape": law.get("shape", "tanh"),
        "velocity_scale_search": ident.friction_velocity_search,
    }


def summary_lines(ident: Identification, validation: Validation | None = None) -> list[str]:
    """What ``armtrack identify`` prints."""
    f = ident.filters[0]
    lines = [
        f"{ident.robot.name}: {ident.regressor.p} standard parameters, {ident.base.rank} base parameters (rank), "
        f"condition number {ident.condition:.3g}, method {ident.settings.method}",
    ]
    if "cutoff_hz" in f:
        lines.append(
            f"filter: band {f['band_hz']:.3g} Hz → Butterworth order {f['order']} zero-phase, cut-off "
            f"{f['cutoff_hz']:.3g} Hz; {f['rate_hz']:g} Hz decimated ×{f['decimation']} to {f['samples']} samples"
        )
    if ident.friction_velocity_search is not None:
        reg = ident.regressor
        v_s = ", ".join(f"{x:.3g}" for x in reg.v_s)
        lead = ", ".join(f"{1e3 * x:.3g}" for x in reg.lead)
        shape = ", ".join("ramp" if r else "tanh" for r in reg.ramp)
        lines.append(
            f"Coulomb law f_c σ((q̇ + T q̈)/v_s), per joint (least residual): v_s = {v_s} rad/s; T = {lead} ms; "
            f"σ = {shape}"
        )
    c = ident.consistency
    lines.append(f"physically consistent: {'yes' if c.ok else 'NO'} (solver: {c.solver})")
    terms = ident.joint_terms()
    for i, j in enumerate(ident.robot.joint_names):
        lines.append(
            f"  {j}: damping {terms['damping'][i]:.4g} N·m·s/rad, friction {terms['friction'][i]:.4g} N·m, "
            f"armature {terms['armature'][i]:.4g} kg·m², residual RMS {ident.residual_rms()[i]:.3g} N·m"
        )
    if validation is not None:
        d = validation.to_dict()
        ident_e, nom_e = d["identified"], d["nominal"]
        lines.append(
            f"validation on {Path(validation.source).name}: torque RMS error "
            f"{100 * ident_e['overall_relative_rms_error']:.2f} % overall, "
            f"{100 * max(ident_e['relative_rms_error']):.2f} % worst joint (nominal URDF: "
            f"{100 * nom_e['overall_relative_rms_error']:.1f} %, {100 * max(nom_e['relative_rms_error']):.1f} %)"
        )
    return lines


__all__ = ["check_outputs", "open_outputs", "output_files", "summary_lines", "to_dict", "write"]

"""The schemes compared: a controller and a velocity source, as registry tables, tuned by one
observer bandwidth ω.

A :class:`Scheme` is a ``[controller]`` and an ``[observer]`` table (what an experiment file
writes; built by :mod:`armtrack.parts.registry`), the parameters ω sets and the rule of each
(``tuned``), and optionally an ``[actuator]`` table of its own (the saturation the high-gain
observer needs; it acts together with the scenario's drives). Values may be written relative
to the arm (:mod:`armtrack.compare.notation`, e.g. ``"case:K1"``, the robot case's K1).
Same-bandwidth rules (ω = 30 rad/s, the paper's L_d, unless stated): the paper's Λ1, K1
wherever a controller has them; every observer or filter with its error poles at ω:

==================== ============================================= ==========================
scheme               controller + velocity source                  ω sets
==================== ============================================= ==========================
paper                backstepping (14) + linear observer (15)      L_d = ω
true_velocity        backstepping (14) + the plant's q̇             (none: the yardstick)
backward_difference  backstepping (14) + (qₖ − qₖ₋₁)/h             (none: Nyquist)
dirty_derivative     backstepping (14) + B/(s + B) difference      B = ω
kalman               backstepping (14) + steady-state Kalman       poles |s| = ω (q_a = ω⁴Rh)
high_gain            backstepping (14), saturated at the effort    ε = 1/ω, α = (2, 1)
                     limits + Khalil's high-gain observer
model_based          backstepping (14) + model-based observer      L_p = 2ω, L_v = ω²
slotine_li           Slotine–Li + linear observer (15)             L_d = ω; Λ = Λ1, K_D = K1
computed_torque      computed torque + dirty derivative            B = ω; poles −Λ1, −30
pd_gravity           PD + gravity + dirty derivative               B = ω; K_p = K1Λ1, K_d = K1
==================== ============================================= ==========================

The Kalman filter's measurement variance is the scenario's encoder error, Δ²/12 + σ² (a
floor of 1e-12 rad² for exact measurements); its gain depends on q_a/R only, so ω fixes it.

A compare file defines its own schemes as tables of the same keys::

    [schemes.kalman_slotine]
    label = "Slotine–Li + Kalman filter"
    controller = { type = "slotine_li", Lambda = "case:Lambda1", K_D = "case:K1" }
    observer = { type = "kalman", measurement_variance = "encoder_variance" }
    tuned = { observer.bandwidth = "w" }      # rules: "w", "c*w", "w^p", "c*w^p", "c/w"
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from armtrack._validation import did_you_mean, with_context
from armtrack.compare import notation
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.parts.build import Components
from armtrack.parts.parameters import read
from armtrack.parts.registry import CONTROLLERS, OBSERVERS

#: the same-bandwidth column's ω (rad/s): the paper's L_d
SAME_BANDWIDTH = 30.0
#: the tuned column's grid over ω (rad/s), for every scheme with an ω
BANDWIDTH_GRID = (30.0, 100.0, 300.0, 1000.0)
#: the tables of a scheme, and the ones ω may tune
TABLES = ("controller", "observer", "actuator")
TUNABLE_TABLES = ("controller", "observer")
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_RULE = re.compile(rf"(?:(?P<c>{_NUMBER})\s*\*\s*)?w(?:\s*\^\s*(?P<p>[+-]?\d+))?|(?P<d>{_NUMBER})\s*/\s*w")


def rule_value(rule: str, w: float) -> float:
    """The value a rule gives at ω = ``w`` (rad/s): ``"w"``, ``"c*w"``, ``"w^p"``, ``"c*w^p"``
    (c·ω^p) or ``"c/w"`` (c/ω); ``ω`` may be written for ``w``.

    Raises:
        ConfigError: any other text.
    """
    m = _RULE.fullmatch(str(rule).replace("ω", "w").replace(" ", ""))
    if m is None:
        raise ConfigError(f"tuning rule {rule!r}: write 'w', 'c*w', 'w^p', 'c*w^p' or 'c/w' (w: the bandwidth ω)")
    if m["d"] is not None:
        return float(m["d"]) / w
    p = int(m["p"] or 1)
    base = w if p == 1 else w * w if p == 2 else w**p
    return base if m["c"] is None else float(m["c"]) * base


@dataclass(frozen=True)
class Scheme:
    """A compared scheme (see the module table).

    Attributes:
        name: identifier.
        label: one line for the report.
        controller, observer: the ``[controller]`` and ``[observer]`` tables (``type`` and keys).
        tuned: ``"controller.KEY"`` / ``"observer.KEY"`` → the rule ω sets it by (empty: ω has
            no effect, one run serves both columns).
        actuator: an ``[actuator]`` table the scheme itself needs (limits act with the
            scenario's: the lower limit per joint; other keys fill the scenario's).
    """

    name: str
    label: str
    controller: Mapping[str, Any] = field(default_factory=lambda: {"type": "backstepping"})
    observer: Mapping[str, Any] = field(default_factory=lambda: {"type": "linear"})
    tuned: Mapping[str, str] = field(default_factory=dict)
    actuator: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"scheme '{self.name}'"
        if not (isinstance(self.name, str) and self.name.replace("_", "").isalnum()):
            raise ConfigError(f"{where}: a name is letters, digits and '_', got {self.name!r}")
        if not isinstance(self.label, str):
            raise ConfigError(f"{where}: label must be a string, got {self.label!r}")
        for key in (*TABLES, "tuned"):
            table = getattr(self, key)
            if not isinstance(table, Mapping):
                raise ConfigError(f"{where}: {key} must be a table, got {table!r}")
            object.__setattr__(self, key, dict(table))
        object.__setattr__(self, "tuned", _flat(self.tuned, where))
        self._check(where)

    def _check(self, where: str) -> None:
        from armtrack.compare.scenarios import check_tables

        check_tables({"controller": self.controller, "observer": self.observer, "actuator": self.actuator}, where)
        comps = Components(controller=self.controller, observer=self.observer)
        for name, rule in self.tuned.items():
            table, _, key = name.partition(".")
            if table not in TUNABLE_TABLES or not key:
                raise ConfigError(
                    f"{where}: tuned '{name}': name a key of the controller or observer, e.g. observer.L_d"
                )
            registry = CONTROLLERS if table == "controller" else OBSERVERS
            params = registry.parameters(comps.type_of(table))
            if key not in params:
                raise ConfigError(
                    f"{where}: tuned '{name}': the {table} {comps.type_of(table)!r} has no parameter '{key}'"
                    f"{did_you_mean(key, params)}; its parameters: {', '.join(params) or 'none'}"
                )
            if key in getattr(self, table):
                raise ConfigError(f"{where}: tuned '{name}' is also given in the {table} table; keep one")
            try:
                value = rule_value(rule, SAME_BANDWIDTH)
                if not params[key].kind.is_gain:
                    read(params[key], value, f"[{table}]", lambda *a: a[1])
            except ConfigError as exc:
                raise with_context(exc, f"{where}: tuned '{name}'") from exc

    @property
    def tunable(self) -> bool:
        """Whether ω matters (the tuned column then has its own runs)."""
        return bool(self.tuned)

    @property
    def sampled_only(self) -> bool:
        """Whether the velocity source exists only at a sample rate (no continuous-time cell)."""
        return bool(
            getattr(OBSERVERS.load(Components(observer=self.observer).type_of("observer")), "sampled_only", False)
        )

    def tables(self, w: float) -> dict[str, dict[str, Any]]:
        """The controller and observer tables at bandwidth ``w`` (rad/s), and the actuator's."""
        out = {key: dict(getattr(self, key)) for key in TABLES}
        for name, rule in self.tuned.items():
            table, _, key = name.partition(".")
            out[table][key] = rule_value(rule, w)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "label": self.label,
            **{k: dict(getattr(self, k)) for k in TABLES},
            "tuned": dict(self.tuned),
        }


def _flat(tuned: Mapping[str, Any], where: str, prefix: str = "") -> dict[str, str]:
    """``{"observer": {"L_d": "w"}}`` (TOML's dotted keys) or ``{"observer.L_d": "w"}`` → the latter."""
    out: dict[str, str] = {}
    for key, value in tuned.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat(value, where, f"{name}."))
        elif isinstance(value, str):
            out[name] = value
        else:
            raise ConfigError(f'{where}: tuned \'{name}\' must be a rule such as "w" or "2*w", got {value!r}')
    return out


_BACKSTEPPING = {"type": "backstepping", "Lambda1": "case:Lambda1", "K1": "case:K1"}

SCHEMES: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme(
            "paper", "paper: backstepping + linear observer", _BACKSTEPPING, {"type": "linear"}, {"observer.L_d": "w"}
        ),
        Scheme("true_velocity", "backstepping + true q̇ (yardstick)", _BACKSTEPPING, {"type": "true_velocity"}),
        Scheme(
            "backward_difference", "backstepping + backward difference", _BACKSTEPPING, {"type": "backward_difference"}
        ),
        Scheme(
            "dirty_derivative",
            "backstepping + dirty derivative",
            _BACKSTEPPING,
            {"type": "dirty_derivative"},
            {"observer.bandwidth": "w"},
        ),
        Scheme(
            "kalman",
            "backstepping + Kalman filter",
            _BACKSTEPPING,
            {"type": "kalman", "measurement_variance": notation.ENCODER_VARIANCE},
            {"observer.bandwidth": "w"},
        ),
        Scheme(
            "high_gain",
            "saturated backstepping + high-gain observer",
            _BACKSTEPPING,
            {"type": "high_gain"},
            {"observer.epsilon": "1/w"},
            actuator={"limits": "effort"},
        ),
        Scheme(
            "model_based",
            "backstepping + model-based observer",
            _BACKSTEPPING,
            {"type": "model_based"},
            {"observer.L_p": "2*w", "observer.L_v": "w^2"},
        ),
        Scheme(
            "slotine_li",
            "Slotine–Li + linear observer",
            {"type": "slotine_li", "Lambda": "case:Lambda1", "K_D": "case:K1"},
            {"type": "linear"},
            {"observer.L_d": "w"},
        ),
        Scheme(
            "computed_torque",
            "computed torque + dirty derivative",
            {
                "type": "computed_torque",
                "K_p": f"case:{SAME_BANDWIDTH:g}*Lambda1",
                "K_d": f"case:Lambda1 + {SAME_BANDWIDTH:g}",
            },
            {"type": "dirty_derivative"},
            {"observer.bandwidth": "w"},
        ),
        Scheme(
            "pd_gravity",
            "PD + gravity + dirty derivative",
            {"type": "pd_gravity", "K_p": "case:K1*Lambda1", "K_d": "case:K1"},
            {"type": "dirty_derivative"},
            {"observer.bandwidth": "w"},
        ),
    )
}

#: the compensating schemes (eq. 14 plus an estimate of what it does not model), compared beside
#: the velocity sources when named (``--schemes … disturbance_observer`` or the group
#: ``compensation``); ω tunes the observer's L_d. The disturbance observer's L_d = 0.5 ω,
#: ω_d = 0.07 ω and a fade-in T_f = 70/ω (5/ω_d). What changed and why (docs/derivations.md,
#: section 5.1; docs/compare.md has the tables): its residual now evaluates the model's inertial
#: terms on the reference (with q̂̇ in them, quantisation noise has a non-zero mean in
#: Ĉ(q, q̂̇)ᵀ q̂̇ and in M̂(qₖ) Δq̂̇, a torque bias ∝ L_d² that made L_d = ω cost 21× on the Panda's
#: encoder cell; 2.1× with q̇_d there, 1.03× with the whole model on the reference), at the
#: period's midpoint (at tₖ the model terms lag the held torque by h/2: 2× the paper arm's sampled
#: error), through a second filter stage (the noise's high frequencies fall by another ω_d/ω)
#: and faded in (the residual returns the observer's start error M̂(q₀) ṽ(0) as a torque
#: impulse: 1.2× the paper's ideal error on the Panda). L_d = ω with these fits the encoder cells
#: (1.04×, 1.09×) but not the paper arm's realistic one (0.13×, with one sample of delay each
#: way); 0.5 ω, 0.07 ω fits both. The earlier rules: L_d = 0.3 ω, ω_d = 0.1 ω, no fade, one stage.
COMPENSATING: dict[str, Scheme] = {
    s.name: s
    for s in (
        Scheme(
            "disturbance_observer",
            "backstepping − momentum disturbance estimate + linear observer",
            {"type": "disturbance_observer", "Lambda1": "case:Lambda1", "K1": "case:K1"},
            {"type": "linear"},
            {"observer.L_d": "0.5*w", "controller.bandwidth": "0.07*w", "controller.fade_in": "70/w"},
        ),
        Scheme(
            "friction_feedforward",
            "backstepping + given friction on q̇_d + linear observer",
            {
                "type": "friction_feedforward",
                "Lambda1": "case:Lambda1",
                "K1": "case:K1",
                "damping": "effort:0.01",
                "friction": "effort:0.02",
                "friction_velocity": 0.05,
            },
            {"type": "linear"},
            {"observer.L_d": "w"},
        ),
        Scheme(
            "integral_backstepping",
            "integral backstepping (anti-windup at the effort limits) + linear observer",
            {
                "type": "integral_backstepping",
                "Lambda1": "case:Lambda1",
                "K1": "case:K1",
                "Lambda_I": "case:Lambda1*Lambda1",
                "limits": "urdf",
            },
            {"type": "linear"},
            {"observer.L_d": "w"},
        ),
        Scheme(
            "adaptive_backstepping",
            "adaptive backstepping (regressor, consistent projection) + linear observer",
            {"type": "adaptive_backstepping", "Lambda1": "case:Lambda1", "K1": "case:K1", "gamma": 1.0},
            {"type": "linear"},
            {"observer.L_d": "w"},
        ),
    )
}
#: names that stand for several schemes in ``--schemes``
GROUPS: dict[str, tuple[str, ...]] = {"velocity": tuple(SCHEMES), "compensation": ("paper", *COMPENSATING)}

KEYS = ("label", *TABLES, "tuned")


def scheme_from_table(name: str, table: object, where: str = "") -> Scheme:
    """A :class:`Scheme` from a TOML table (``label``, ``controller``, ``observer``, ``tuned``, ``actuator``)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}scheme '{name}' must be a table of keys, got {table!r}")
    for key in table:
        if key not in KEYS:
            raise ConfigError(
                f"{where}scheme '{name}': unknown key '{key}'{did_you_mean(key, KEYS)}; valid keys: {', '.join(KEYS)}"
            )
    return Scheme(name=name, **{"label": name, **table})


def resolve_schemes(names: object, extra: Mapping[str, Scheme] | None = None) -> list[Scheme]:
    """Schemes by name, from :data:`SCHEMES`, :data:`COMPENSATING` and ``extra`` (e.g. a file's),
    a name of :data:`GROUPS` standing for its schemes; for ``None`` the velocity sources
    (:data:`SCHEMES`) and ``extra``."""
    known = {**SCHEMES, **COMPENSATING, **(extra or {})}
    if names is None:
        return list({**SCHEMES, **(extra or {})}.values())
    out: list[Scheme] = []
    for name in names:  # type: ignore[attr-defined]
        if name in GROUPS and name not in known:
            out.extend(known[n] for n in GROUPS[name] if known[n] not in out)
            continue
        if name not in known:
            valid = [*known, *GROUPS]
            raise UnknownNameError(f"unknown scheme '{name}'{did_you_mean(name, valid)}; known: {', '.join(valid)}")
        if known[name] not in out:
            out.append(known[name])
    return out


__all__ = [
    "BANDWIDTH_GRID",
    "COMPENSATING",
    "GROUPS",
    "SAME_BANDWIDTH",
    "SCHEMES",
    "Scheme",
    "resolve_schemes",
    "rule_value",
    "scheme_from_table",
]

"""Gain matrices, validated once when they are built, and the paper's three gains together.

A gain is given as a scalar (``s·I``), a vector (``diag(v)``) or an ``(n, n)`` matrix, and
must be symmetric positive definite of the robot's size n = nv. Validated gains are frozen
dataclasses holding read-only arrays. :class:`GainSet` is Λ1, K1 (eq. 14) and L_d (eq. 15)
of one run, used by the batch engine and the Section 4 analysis alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError, GainError

GainLike = float | int | np.ndarray | list[float] | list[list[float]]

#: The paper's Section 5 gains: Λ1 = 2 I, K1 = 30 I, L_d = 30 I.
PAPER_LAMBDA1 = 2.0
PAPER_K1 = 30.0
PAPER_LD = 30.0
#: prefix of a gain scaled by the diagonal of the mass matrix at q0: ``"mdiag:s"`` means
#: K1 = s·diag(M_11(q0), …, M_nn(q0)) (N·m·s/rad), in experiment files, ``armtrack track
#: --gains`` and :func:`armtrack.simulate_batch`
MDIAG = "mdiag:"


@dataclass(frozen=True, eq=False)
class Gain:
    """A symmetric positive-definite gain matrix, shape ``(n, n)``.

    Build with :meth:`of`. ``eigmin``/``eigmax`` are the λ_m/λ_M (or k_m/k_M, l_m/l_M) of
    the paper's Section 4. Two gains are equal when their names and matrices are.
    """

    name: str
    matrix: np.ndarray
    eigmin: float = field(init=False)
    eigmax: float = field(init=False)
    is_diagonal: bool = field(init=False)

    def __post_init__(self) -> None:
        try:
            K = np.array(self.matrix, dtype=float)
        except (TypeError, ValueError) as exc:
            raise GainError(f"gain {self.name} must be a matrix of numbers; got {self.matrix!r}") from exc
        if K.ndim != 2 or K.shape[0] != K.shape[1] or K.shape[0] == 0:
            raise GainError(
                f"gain {self.name} must be a square matrix, got shape {K.shape}; use Gain.of(value, n, name) "
                "for a scalar or a vector"
            )
        if not np.all(np.isfinite(K)):
            raise GainError(f"gain {self.name} contains NaN or inf: {K.tolist()}")
        scale = max(1.0, float(np.abs(K).max()))
        if not np.allclose(K, K.T, rtol=0.0, atol=1e-12 * scale):
            raise GainError(
                f"gain {self.name} must be symmetric; got {K.tolist()} (use (K + K.T)/2 if the asymmetry is round-off)"
            )
        K = 0.5 * (K + K.T)
        eig = np.linalg.eigvalsh(K)
        if eig.min() <= 0.0:
            raise GainError(
                f"gain {self.name} must be positive definite; its eigenvalues are "
                f"{np.round(eig, 12).tolist()} (the smallest must be > 0)"
            )
        K.setflags(write=False)
        object.__setattr__(self, "matrix", K)
        object.__setattr__(self, "eigmin", float(eig.min()))
        object.__setattr__(self, "eigmax", float(eig.max()))
        object.__setattr__(self, "is_diagonal", bool(np.count_nonzero(K - np.diag(np.diag(K))) == 0))

    @classmethod
    def of(cls, value: GainLike | Gain, n: int, name: str) -> Gain:
        """Build an ``(n, n)`` gain from a scalar, a length-n vector or an n×n matrix."""
        if isinstance(value, Gain):
            if value.n != n:
                raise GainError(f"gain {name} is {value.n}×{value.n}, the robot has n = {n} joints")
            return value
        if _validation.is_bool(value):  # np.array(True, dtype=float) would be a gain of 1
            raise GainError(f"gain {name} must be a number, a vector or a matrix of numbers; got {value!r} (a boolean)")
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise GainError(f"gain {name} must be a number, a vector or a matrix; got {value!r}") from exc
        if arr.ndim == 0:
            arr = float(arr) * np.eye(n)
        elif arr.ndim == 1:
            if arr.shape != (n,):
                raise GainError(f"gain {name} as a vector needs {n} entries (one per joint), got {arr.shape[0]}")
            arr = np.diag(arr)
        elif arr.shape != (n, n):
            raise GainError(f"gain {name} must be {n}×{n} for this robot, got shape {arr.shape}")
        return cls(name, arr)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Gain):
            return NotImplemented
        return self.name == other.name and np.array_equal(self.matrix, other.matrix)

    def __hash__(self) -> int:
        return hash((self.name, self.matrix.tobytes()))

    @property
    def n(self) -> int:
        return int(self.matrix.shape[0])

    @property
    def diagonal(self) -> np.ndarray:
        return np.diag(self.matrix).copy()

    def to_list(self) -> list[list[float]]:
        return self.matrix.tolist()


#: the names of the paper's three gains, in the order of a (Lambda1, K1, L_d) triple
GAIN_SET_NAMES = ("Lambda1", "K1", "L_d")


@dataclass(frozen=True)
class GainSet:
    """The gains of eqs. (11), (14), (15): Λ1 (1/s), K1 (N·m·s/rad), L_d (1/s).

    Each field is a number (× I), a per-joint vector, an ``(n, n)`` matrix or a :class:`Gain`;
    the defaults are the paper's 2, 30, 30. ``GainSet(...)`` keeps them as given (the size n is
    not known yet: the batch engine validates them against its robot); :meth:`of`,
    :meth:`validated` and :meth:`coerce` return a :class:`ValidatedGainSet`, whose fields are
    symmetric positive-definite ``(n, n)`` :class:`Gain` objects, as the Section 4 analysis
    needs (``.K1.eigmin`` = k_m, …).
    """

    Lambda1: GainLike | Gain = PAPER_LAMBDA1
    K1: GainLike | Gain = PAPER_K1
    L_d: GainLike | Gain = PAPER_LD

    @classmethod
    def of(
        cls,
        n: int,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        L_d: GainLike | Gain = PAPER_LD,
    ) -> ValidatedGainSet:
        """A validated set for n joints, from scalars (``s·I``), vectors (diagonals) or ``(n, n)`` matrices."""
        return ValidatedGainSet(Gain.of(Lambda1, n, "Lambda1"), Gain.of(K1, n, "K1"), Gain.of(L_d, n, "L_d"))

    def validated(self, n: int) -> ValidatedGainSet:
        """This set validated for n joints (fields become :class:`Gain`)."""
        return GainSet.of(n, self.Lambda1, self.K1, self.L_d)

    @classmethod
    def coerce(cls, gains: object, n: int) -> ValidatedGainSet:
        """A validated set from a GainSet, an object with ``.gains`` (e.g. a GainDesign), a
        mapping ``{"Lambda1", "K1", "L_d"}`` or a triple ``(Lambda1, K1, L_d)``.

        Raises:
            ConfigError: another kind of value, or unknown names in a mapping.
            GainError: a gain that is not symmetric positive definite of size n.
        """
        if isinstance(gains, GainSet):
            return gains.validated(n)
        inner = getattr(gains, "gains", None)
        if isinstance(inner, GainSet):
            return inner.validated(n)
        if isinstance(gains, Mapping):
            unknown = sorted(set(gains) - set(GAIN_SET_NAMES))
            if unknown:
                raise ConfigError(f"unknown gain names {unknown}; valid names: {', '.join(GAIN_SET_NAMES)}")
            return cls.of(n, **gains)
        if isinstance(gains, (tuple, list)) and len(gains) == 3:
            return cls.of(n, *gains)
        raise ConfigError(
            f"gains must be a GainSet, a mapping {{'Lambda1': .., 'K1': .., 'L_d': ..}} or a triple "
            f"(Lambda1, K1, L_d); got {gains!r}"
        )

    def _checked(self) -> tuple[Gain, Gain, Gain]:
        gains = (self.Lambda1, self.K1, self.L_d)
        if not all(isinstance(g, Gain) for g in gains):
            raise ConfigError("this GainSet holds gains as given; call .validated(n) first (n = number of joints)")
        return gains  # type: ignore[return-value]

    def to_dict(self) -> dict:
        """Each gain's matrix and extreme eigenvalues (a validated set)."""
        return {
            name: {"matrix": g.to_list(), "eigmin": g.eigmin, "eigmax": g.eigmax}
            for name, g in zip(GAIN_SET_NAMES, self._checked(), strict=True)
        }

    def describe(self) -> str:
        """One line, e.g. ``"Λ1 = 2 I, K1 = 30 I, L_d = 30 I"`` (a validated set)."""

        def one(sym: str, g: Gain) -> str:
            if g.is_diagonal and np.allclose(g.diagonal, g.diagonal[0]):
                return f"{sym} = {_num(g.diagonal[0])} I"
            return f"{sym}: eigenvalues in [{_num(g.eigmin)}, {_num(g.eigmax)}]"

        return ", ".join(one(sym, g) for sym, g in zip(("Λ1", "K1", "L_d"), self._checked(), strict=True))


@dataclass(frozen=True, eq=False)
class ValidatedGainSet(GainSet):
    """A :class:`GainSet` validated for n joints (from :meth:`GainSet.of`, :meth:`~GainSet.validated`
    or :meth:`~GainSet.coerce`): Λ1 (1/s), K1 (N·m·s/rad) and L_d (1/s), each a symmetric
    positive-definite ``(n, n)`` :class:`Gain`. Equal to a GainSet holding the same gains."""

    Lambda1: Gain
    K1: Gain
    L_d: Gain

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GainSet):
            return NotImplemented
        return (self.Lambda1, self.K1, self.L_d) == (other.Lambda1, other.K1, other.L_d)

    def __hash__(self) -> int:
        return hash((self.Lambda1, self.K1, self.L_d))


def _num(x: float) -> str:
    """A number for a sentence: ``2``, ``30``, ``0.0125``, ``1.234e+05``."""
    x = float(x)
    if x == 0.0 or not np.isfinite(x):
        return f"{x:g}"
    if abs(x) >= 1e5 or abs(x) < 1e-3:
        return f"{x:.4g}"
    return f"{x:.6g}" if abs(x) < 10 else f"{x:.5g}" if abs(x) < 1e3 else f"{x:.1f}"

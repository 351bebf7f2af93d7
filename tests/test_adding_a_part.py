"""docs/adding-a-part.md walked as a reader would: the page's module saved from its own code
block, its registry line added, its experiment file and commands run, the new observer's
estimate checked against the α–β recursion in plain numpy, and the generic test of every
registered part (tests/test_part_forms.py) run on it. The page cannot go stale without this
test failing.
"""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest

from armtrack.cli import main
from armtrack.errors import ConfigError
from armtrack.experiment import experiment_from_dict, load_experiment
from armtrack.parts import registry

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "adding-a-part.md"
MODULE = "alpha_beta_from_the_page"  # the page's module, saved under this name in a scratch folder


def fenced(lang: str) -> list[str]:
    """The page's fenced blocks of language ``lang``, in page order."""
    text = PAGE.read_text(encoding="utf-8")
    return re.findall(rf"^```{lang}\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL)


def the_module() -> str:
    (code,) = [b for b in fenced("python") if b.startswith("# src/armtrack/parts/")]
    return code


def tomls() -> dict[str, str]:
    """The page's TOML blocks by the file name their first line gives (``# NAME.toml: …``)."""
    out = {}
    for block in fenced("toml"):
        name = re.match(r"# (\S+\.toml):", block)
        assert name, f"a TOML block of the page does not start with '# NAME.toml:': {block[:60]!r}"
        out[name.group(1)] = block
    return out


def commands() -> list[str]:
    """Every command of the page's bash blocks, in page order."""
    return [line for block in fenced("bash") for line in block.strip().split("\n")]


def the_registry_line() -> tuple[str, str]:
    """(name, "module:Class") of the page's registry line."""
    (line,) = [b for b in fenced("python") if re.fullmatch(r'\s*"\w+": "[\w.]+:\w+",\s*', b)]
    name, target = re.findall(r'"([^"]+)"', line)
    return name, target


@pytest.fixture
def registered(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[str, type]:
    """The page's observer saved as a module of a scratch folder and added to the registry as its
    line says (the line's module path replaced by the scratch module's)."""
    (tmp_path / f"{MODULE}.py").write_text(the_module(), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, MODULE, raising=False)
    name, target = the_registry_line()
    assert target.startswith("armtrack.parts.observers."), target
    monkeypatch.setitem(registry.OBSERVERS._entries, name, f"{MODULE}:{target.partition(':')[2]}")
    monkeypatch.chdir(tmp_path)
    return name, registry.OBSERVERS.load(name)


def alpha_beta(y: np.ndarray, h: float, alpha: float, beta: float) -> np.ndarray:
    """The α–β recursion in plain numpy over samples y ``(T, n)`` from q̂₀⁻ = y₀, v̂₀⁻ = 0:
    the velocity estimates ``(T, n)`` (the page's equations, for joints with nq = nv)."""
    q_pred, v_pred = y[0].copy(), np.zeros(y.shape[1])
    out = np.empty_like(y)
    for k, yk in enumerate(y):
        r = yk - q_pred
        v = v_pred + beta / h * r
        out[k] = v
        q_pred, v_pred = q_pred + alpha * r + h * v, v
    return out


def test_the_page_has_one_module_one_registry_line_one_file_and_its_commands() -> None:
    assert "class AlphaBetaObserver(Observer)" in the_module()
    assert the_registry_line() == ("alpha_beta", "armtrack.parts.observers.alpha_beta:AlphaBetaObserver")
    files = tomls()
    assert list(files) == ["alpha_beta.toml", "alpha_beta_sweep.toml", "alpha_beta_compare.toml"]
    assert 'type = "alpha_beta"' in files["alpha_beta.toml"]
    assert '"observer.beta"' in files["alpha_beta_sweep.toml"]
    assert 'type = "alpha_beta"' in files["alpha_beta_compare.toml"]
    verbs = [shlex.split(c)[1] for c in commands()]
    assert verbs == ["run", "track", "sweep", "compare"], verbs
    assert "adding-a-part" in (ROOT / "docs" / "index.md").read_text(encoding="utf-8")


@pytest.mark.slow
def test_the_experiment_file_and_the_commands_of_the_page_run(registered: tuple[str, type], tmp_path: Path) -> None:
    _, cls = registered
    for name, text in tomls().items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    for line in commands():
        argv = shlex.split(line)
        assert argv[0] == "armtrack"
        if argv[1] in ("sweep", "compare"):  # one process: the registry line is patched in this one only
            argv += ["--workers", "1"]
        assert main(argv[1:]) == 0, line
    run = json.loads((tmp_path / "armtrack-out" / "alpha_beta" / "summary.json").read_text(encoding="utf-8"))
    assert json.dumps(run).count("AlphaBetaObserver") >= 1
    track = (tmp_path / "armtrack-out" / "alpha_beta_track" / "summary.json").read_text(encoding="utf-8")
    assert '"alpha": 0.4' in track and '"beta": 0.08' in track

    # the sweep ran the file at each β, and the comparison scored the tracker in both scenarios
    import pandas as pd

    sweep = pd.read_parquet(tmp_path / "armtrack-out" / "alpha_beta_sweep" / "results.parquet")
    assert sorted(sweep["observer.beta"]) == [0.05, 0.1, 0.2] and set(sweep["status"]) == {"ok"}
    assert np.all(np.isfinite(sweep["rms_tracking_error"]))
    table = json.loads((tmp_path / "armtrack-out" / "alpha_beta_compare" / "comparison.json").read_text("utf-8"))
    rows = [r for r in table["rows"] if r["scheme"] == "alpha_beta"]
    assert {(r["scenario"], r["tuning"]) for r in rows} == {
        (s, c) for s in ("sampled", "encoder") for c in ("same_bandwidth", "tuned")
    }
    assert all(np.isfinite(r["rms_error"]) and r["rms_error"] < 0.05 for r in rows), rows

    # the estimate of the file's run is the α–β recursion on its samples (no sensor stage: y = q)
    exp = load_experiment(tmp_path / "alpha_beta.toml")
    result = exp.simulate()
    obs = exp.parts()["observer"]
    assert isinstance(obs, cls) and (obs.alpha, obs.beta, obs.h) == (0.5, 0.1, 1e-3)
    assert np.allclose(np.diff(result.t), 1e-3, rtol=0, atol=1e-12), "one record per sample"
    want = alpha_beta(result.q, 1e-3, 0.5, 0.1)
    assert np.max(np.abs(result.v_hat - want)) <= 1e-9 * max(1.0, float(np.max(np.abs(want))))
    # and the loop tracks: the tracking error q − q_d decays (by far more than 10× from the first
    # second to the last), and the velocity estimate follows q̇ to a few mrad/s
    error = np.abs(result.q - result.q_ref).max(axis=1)
    first, last = result.t <= 1.0, result.t >= result.t[-1] - 1.0
    assert error[last].max() < 0.1 * error[first].max()
    assert np.max(np.abs(result.v_hat - result.v)[last]) < 0.05  # rad/s


def test_the_registry_checks_the_new_keys(registered: tuple[str, type]) -> None:
    name, _ = registered
    tables = {"robot": {"example": "paper_arm"}, "trajectory": {"family": "paper2"}}
    tables["simulation"] = {"mode": "sampled", "rate": 1000.0, "t_final": 0.1}
    with pytest.raises(ConfigError, match=r"unknown key 'alpa'.*did you mean 'alpha'"):
        experiment_from_dict({**tables, "observer": {"type": name, "alpa": 0.5}}).parts()
    with pytest.raises(ConfigError, match=r"\[observer\].*2 alpha \+ beta < 4"):
        experiment_from_dict({**tables, "observer": {"type": name, "alpha": 1.9, "beta": 0.5}}).parts()


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["paper", "panda"])
@pytest.mark.parametrize("which", ["default", "other"])
def test_the_generic_forms_test_covers_the_new_observer(registered: tuple[str, type], arm: str, which: str) -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    try:
        import test_part_forms as forms
    finally:
        sys.path.pop(0)
    name, _ = registered
    assert ("observer", name) in forms.registered()
    assert forms.other_parameters("observer", name) == {"alpha": 0.75, "beta": pytest.approx(0.15)}
    forms.test_per_run_batch_and_compiled_forms_agree(arm, "observer", name, which)


@pytest.mark.slow
def test_a_sweep_whose_runs_cannot_build_the_part_exits_7_with_the_reason(
    registered: tuple[str, type], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A part registered at run time only (not in the package's registry file) is unknown to the
    worker processes: every run stops on an error, and the sweep says so instead of exiting 0."""
    for name, text in tomls().items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    code = main(["sweep", "alpha_beta_sweep.toml", "--out", "armtrack-out/spawned", "--workers", "2", "--no-progress"])
    assert code == 7
    err = capsys.readouterr().err
    assert "3 run(s) stopped on an error" in err and "unknown observer 'alpha_beta'" in err

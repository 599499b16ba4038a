"""Every snippet of docs/python-api.md runs as written (from the repository root, in one namespace, in order):
the ones marked ``<!-- snippet: fast -->`` always, all of them (``slow``) with the slow tests."""

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "python-api.md"


def snippets():
    text = DOC.read_text()
    return [(m.group(1), m.group(2)) for m in
            re.finditer(r"<!-- snippet: (fast|slow) -->\s*```python\n(.*?)```", text, flags=re.S)]


def test_every_python_block_is_marked():
    n_blocks = DOC.read_text().count("```python")
    assert n_blocks == len(snippets()) >= 4


def _run(kinds, monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT)
    ns = {"__name__": "__doc_snippet__"}
    for kind, code in snippets():
        if kind not in kinds:
            continue
        # outputs of the snippets (results/...) go to tmp_path
        code = code.replace('"results/', f'"{tmp_path}/results/').replace('f"results/', f'f"{tmp_path}/results/')
        exec(compile(code, f"{DOC.name}:{kind}", "exec"), ns)   # noqa: S102
    return ns


def test_fast_snippets_run(monkeypatch, tmp_path, capsys, restore_logging):
    ns = _run({"fast"}, monkeypatch, tmp_path)
    out = capsys.readouterr().out
    assert "dike-demo ['cover', 'drain', 'embankment', 'foundation'] [0.0, 22357.0] 30.0" in out
    assert "refused: materials.embankment.phi" in out
    assert ns["scene"].processes and all(p.relax_steps == 100 for p in ns["scene"].processes
                                         if p.kind in ("condense", "evaporate"))


@pytest.mark.slow
def test_all_snippets_run(monkeypatch, tmp_path, capsys, restore_logging):
    _run({"fast", "slow"}, monkeypatch, tmp_path)
    out = capsys.readouterr().out
    assert out.count("FoS = ") == 3 and "states in" in out


@pytest.fixture
def restore_logging():
    import logging

    names = ("rev2dike", "rev_sim", "surrogate", "dike_fem")
    saved = {n: (logging.getLogger(n).level, list(logging.getLogger(n).handlers)) for n in names}
    env = os.environ.get("REV2DIKE_PROGRESS")
    yield
    for n, (lvl, hs) in saved.items():
        lg = logging.getLogger(n)
        lg.setLevel(lvl)
        lg.handlers[:] = hs
    if env is None:
        os.environ.pop("REV2DIKE_PROGRESS", None)

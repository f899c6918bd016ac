"""Proofs that can fail: every deliberately wrong variant of every obligation is refuted with a
counterexample (a sign flipped, a margin dropped, k = 2 instead of 3, a phase forgotten), and
every obligation itself is proved, with satisfiable assumptions."""

from __future__ import annotations

import pytest

from proofs import load_all
from proofs.core import REGISTRY

load_all()

NAMES = sorted(REGISTRY)  # a fixed order: xdist workers must collect the same tests
CASES = [(n, v) for n in NAMES for v in REGISTRY[n].variants]


def test_every_obligation_has_a_wrong_variant():
    assert all(ob.variants for ob in REGISTRY.values()), [n for n, ob in REGISTRY.items() if not ob.variants]


@pytest.mark.parametrize("name", NAMES)
def test_obligation_is_proved(name):
    out = REGISTRY[name].check(None)
    assert out.status == "proved", out.detail


@pytest.mark.parametrize(("name", "variant"), CASES, ids=[f"{n}:{v}" for n, v in CASES])
def test_wrong_variant_is_refuted(name, variant):
    out = REGISTRY[name].check(variant)
    assert out.status == "refuted", f"{REGISTRY[name].variants[variant]}: {out.status} {out.detail}"
    assert out.counterexample, "a refutation must come with a counterexample"


def test_vacuous_assumptions_are_a_failure():
    import z3

    from proofs.core import prove

    x = z3.Real("x")
    assert prove([x > 1, x < 0], x == 5).status == "vacuous"
    assert prove([x > 1], x > 0).status == "proved"
    assert prove([x > -1], x > 0).status == "refuted"


def test_python_m_proofs_exits_zero():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "proofs", "-j", "1"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "0 failed" in r.stdout


def test_obligations_md_is_current():
    import contextlib
    import io
    from pathlib import Path

    from proofs.__main__ import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["--markdown"])
    text = Path(__file__).resolve().parents[1].joinpath("proofs", "OBLIGATIONS.md").read_text()
    assert text == buf.getvalue(), "regenerate: python -m proofs --markdown > proofs/OBLIGATIONS.md"

"""The shared element harness (PyBaMM-style standard tests): every element model, with its own example
parameters, runs the same checks (``tests/engine/element_harness.py`` lists them)."""
import pytest

from drawbar.consists.registry import models
from tests.engine.element_harness import check_engagement, check_run

CASES = [(model, i, p) for model, cls in models().items() for i, p in enumerate(cls.examples())]
IDS = [f"{m}-{i}" for m, i, _ in CASES]


def test_every_model_has_examples():
    assert CASES, "no element models found"
    for model, cls in models().items():
        assert cls.examples(), model


@pytest.mark.parametrize("model,i,params", CASES, ids=IDS)
def test_force_starts_at_zero_on_engagement(model, i, params):
    check_engagement(params)


@pytest.mark.parametrize("model,i,params", CASES, ids=IDS)
def test_element_harness(model, i, params):
    check_run(params)

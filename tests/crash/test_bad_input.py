"""Bad crash input: a clear error naming the field, and nothing written (scenario and CLI)."""
import copy

import pytest

from drawbar.consists.scenario import ScenarioError, validate
from drawbar.service.cli import main

from ._docs import GEAR, end, trains_doc, zone


def _problems(doc):
    with pytest.raises(ScenarioError) as exc:
        validate(doc)
    return exc.value.problems


def test_force_crush_curve_with_decreasing_stroke():
    doc = trains_doc(end_el=end(z=zone(crush=(0.02, 0.4, 0.3))))
    (path, msg), = _problems(doc)
    assert path.startswith("gears.end") and "increase" in msg and "0.3" in msg


def test_shear_force_below_tube_force():
    doc = trains_doc(end_el=end(shear=1.0e6))
    (path, msg), = _problems(doc)
    assert path.startswith("gears.end") and "shear_force_N" in msg and "1.2e+06" in msg


def test_negative_gap():
    e = end()
    e["parts"][1]["gap_m"] = -0.05
    (path, msg), = _problems(trains_doc(end_el=e))
    assert path.startswith("gears.end") and "gap_m" in msg and "-0.05" in msg


def test_cli_writes_nothing_for_bad_input(tmp_path, capsys):
    import json  # the scenario as a JSON file: same schema as TOML

    doc = trains_doc(end_el=end(z=zone(crush=(0.02, 0.4, 0.3))))
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["run", str(f), "--out", str(out), "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "gears.end" in err and "increase" in err
    assert not out.exists() or not any(out.iterdir())


def test_good_input_validates():
    validate(copy.deepcopy(trains_doc()))


@pytest.mark.parametrize("element,field,words,given", [
    ({"model": "parallel", "parts": [end(), GEAR]}, "parts[0]", "not a parallel", "parallel"),
    ({"model": "anticlimber", "gap_m": 0.1, "structure": end()}, "structure", "plain element", "parallel"),
    ({"model": "side_buffers", "buffer": {"model": "side_buffers", "buffer": GEAR}}, "buffer", "not a composite",
     "side_buffers"),
    ({"model": "series", "a": {"model": "series", "a": GEAR, "b": zone()}, "b": GEAR}, "a", "not another series",
     "series"),
])
def test_a_composite_nested_deeper_than_the_tree_is_refused_with_its_field(element, field, words, given):
    """The composites are compiled as trees of a fixed depth (buffers/tree.py): a deeper nesting is a
    clear error naming the field and what was given, not a silent fallback."""
    (path, msg), = _problems(trains_doc(end_el=element))
    assert path.startswith("gears.end") and field in f"{path} {msg}" and words in msg, (path, msg)
    assert f"got a {given!r}" in msg, msg

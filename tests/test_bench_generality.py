"""benchmarks/bench_generality.py's command line: a --setting value is typed, a wrong key or
value or member name is one line before any session runs (the module is loaded from its
file: ``benchmarks/`` is not a package)."""

import pytest

from benchmark_module import load_benchmark


def _bench():
    return load_benchmark("bench_generality")


def test_a_setting_value_is_typed():
    value = _bench()._setting_value
    assert value("true") is True and value("False") is False and value("none") is None
    assert value("3") == 3 and isinstance(value("3"), int)
    assert value("0.004") == 0.004
    assert value("zero") == "zero"


def test_a_wrong_setting_key_is_refused_before_any_session(capsys):
    with pytest.raises(SystemExit) as stop:
        _bench().main(["--objects", "can", "--setting", "no_such_field=1"])
    assert stop.value.code == 2
    assert "--setting" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["--objects", "can", "--setting", "thin=-1"], "thin must be None or a spacing"),
    (["--objects", "duck"], "not member(s) of the generality set: duck"),
])
def test_a_wrong_value_or_member_is_one_line(argv, words):
    from posecom.errors import PosecomError

    with pytest.raises(PosecomError, match=words.replace("(", r"\(").replace(")", r"\)")):
        _bench().main(argv)

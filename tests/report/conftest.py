"""A small finished run, made once for the report tests (sphere, 5 wraps, with figures)."""

import pytest


@pytest.fixture(scope="session")
def report_run(tmp_path_factory):
    from click.testing import CliRunner

    from posecom.cli import main

    out = tmp_path_factory.mktemp("report") / "sphere"
    result = CliRunner().invoke(main, ["run", "--object", "sphere", "--max-wraps", "5",
                                       "--out", str(out)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out

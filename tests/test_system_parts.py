"""A missing system part: a skip with its reason here, a failure naming it and its install line in CI."""

from __future__ import annotations

import pytest
from system_parts import missing, require_module, require_program


@pytest.mark.parametrize("ci", ["", "false"])
def test_locally_a_missing_part_is_a_skip_that_says_what_and_how(monkeypatch, ci):
    monkeypatch.setenv("CI", ci)
    with pytest.raises(pytest.skip.Exception, match=r"no_such_tool is not on PATH\).*install: apt-get install x"):
        require_program("no_such_tool", "a tool", "apt-get install x")


@pytest.mark.parametrize("ci", ["true", "TRUE", "1"])
def test_in_ci_a_missing_part_fails_the_run(monkeypatch, ci):
    monkeypatch.setenv("CI", ci)
    with pytest.raises(pytest.fail.Exception, match=r"CI=true and a wheel \(ModuleNotFoundError.*install: pip x"):
        require_module("no_such_module_here", "a wheel", "pip x")
    with pytest.raises(pytest.fail.Exception, match="CI=true and cc is missing; install: apt-get install gcc"):
        missing("cc", "apt-get install gcc")


def test_a_part_that_is_there_is_returned(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert require_module("json", "json", "-").dumps(1) == "1"
    assert require_program("sh", "a shell", "-").endswith("/sh")

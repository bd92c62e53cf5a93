"""The GitHub workflows do what the README and the release promise. Nothing here runs them; the
schema check (check-jsonschema, in .ci/run and ci.yml) catches what GitHub would reject, and these
tests what it would accept but what would silently stop checking or releasing."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path
from typing import Any

import pytest
from ruamel.yaml import YAML  # check-jsonschema's YAML reader (a dev dependency)

ROOT = Path(__file__).resolve().parent.parent
WORKFLOWS = ROOT / ".github" / "workflows"


def _load(name: str) -> dict[str, Any]:
    return YAML(typ="safe").load((WORKFLOWS / name).read_text(encoding="utf-8"))


def _steps(job: dict[str, Any]) -> list[dict[str, Any]]:
    return job.get("steps", [])


def _runs(job: dict[str, Any]) -> list[str]:
    """The shell lines of a job's steps."""
    return [line.strip() for s in _steps(job) for line in str(s.get("run", "")).splitlines() if line.strip()]


def _triggers(wf: dict[str, Any]) -> dict[str, Any]:
    # YAML 1.1 reads the key `on` as True; ruamel's safe loader (YAML 1.2) keeps "on".
    return wf.get("on", wf.get(True))


def readme_test_command() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    (command,) = [line for line in re.findall(r"^uv run .*$", quick, re.M) if "pytest" in line]
    return command.strip()


def test_ci_runs_the_readme_test_command_on_linux_and_windows() -> None:
    ci = _load("ci.yml")
    assert {"push", "pull_request"} <= set(_triggers(ci))
    (job,) = [j for j in ci["jobs"].values() if readme_test_command() in _runs(j)]
    assert set(job["strategy"]["matrix"]["os"]) >= {"ubuntu-latest", "windows-latest"}
    assert job["runs-on"] == "${{ matrix.os }}"
    assert "uv sync --locked" in _runs(job)
    assert ci["env"]["QT_QPA_PLATFORM"] == "offscreen"


def test_ci_lints_the_layers_and_the_workflows() -> None:
    runs = [line for job in _load("ci.yml")["jobs"].values() for line in _runs(job)]
    assert "uv run lint-imports" in runs
    assert any(
        line.startswith("uv run check-jsonschema --builtin-schema vendor.github-workflows") for line in runs
    )


def test_ci_run_lints_before_the_readme_test_command() -> None:
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    order = [
        "uv sync --locked",
        "uv run lint-imports",
        "uv run check-jsonschema --builtin-schema vendor.github-workflows .github/workflows/*.yml",
        readme_test_command(),
    ]
    assert [lines.index(c) for c in order] == sorted(lines.index(c) for c in order)
    # the README's command as written, then the slow tests it leaves out: the last two lines
    assert lines[-2:] == [readme_test_command(), f"{readme_test_command()} -m slow"]


def test_the_readme_test_command_lists_the_slowest_and_leaves_out_the_slow() -> None:
    """`uv run pytest` is all of .ci/run's default run: the options are pyproject's addopts."""
    assert readme_test_command() == "uv run pytest"
    pytest_ini = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["pytest"]
    addopts = shlex.split(pytest_ini["ini_options"]["addopts"])
    assert "--durations=10" in addopts
    assert addopts[addopts.index("-m") + 1] == "not slow"
    assert any(m.startswith("slow:") for m in pytest_ini["ini_options"]["markers"])


def test_ci_runs_the_slow_tests_after_the_readme_test_command() -> None:
    (job,) = [j for j in _load("ci.yml")["jobs"].values() if readme_test_command() in _runs(j)]
    runs = _runs(job)
    assert runs.index(f"{readme_test_command()} -m slow") > runs.index(readme_test_command())


@pytest.fixture(scope="module")
def release() -> dict[str, Any]:
    return _load("release.yml")


def _job_on(release: dict[str, Any], os_prefix: str) -> dict[str, Any]:
    (job,) = [j for j in release["jobs"].values() if str(j["runs-on"]).startswith(os_prefix)]
    return job


def test_release_runs_on_a_version_tag(release: dict[str, Any]) -> None:
    assert _triggers(release)["push"]["tags"] == ["v*"]


@pytest.mark.parametrize(
    ("os_prefix", "build", "smoke", "artifact"),
    [
        (
            "ubuntu",
            "bash installer/build_linux.sh",
            "installer/smoke_test.py",
            "dist/heading-gui-*-linux-*.tar.gz",
        ),
        (
            "windows",
            "installer\\heading-gui.spec",
            "installer\\smoke_test.py",
            "dist/heading-gui-*-setup.exe",
        ),
    ],
)
def test_release_builds_smoke_tests_and_uploads_on_a_tag(
    release: dict[str, Any], os_prefix: str, build: str, smoke: str, artifact: str
) -> None:
    job = _job_on(release, os_prefix)
    runs = _runs(job)
    first = {name: next((i for i, line in enumerate(runs) if name in line), None) for name in (build, smoke)}
    assert first[build] is not None and first[smoke] is not None and first[build] < first[smoke], runs
    (upload,) = [s for s in _steps(job) if str(s.get("uses", "")).startswith("actions/upload-artifact@")]
    assert upload["if"] == "startsWith(github.ref, 'refs/tags/')"
    assert upload["with"]["path"] == artifact
    assert upload["with"]["if-no-files-found"] == "error"
    # The upload comes after the smoke tests: a broken build is never uploaded.
    assert _steps(job).index(upload) == len(_steps(job)) - 1


def test_windows_release_makes_the_inno_setup_installer(release: dict[str, Any]) -> None:
    runs = _runs(_job_on(release, "windows"))
    iscc = next(i for i, line in enumerate(runs) if line.startswith("iscc installer\\heading-gui.iss"))
    smoke = [i for i, line in enumerate(runs) if "smoke_test.py" in line]
    # The bundle before iscc, the installed program after it.
    assert min(smoke) < iscc < max(smoke)
    assert any("/VERYSILENT" in line for line in runs)

"""The install's extras: triton (``gpu``) and playwright (``viewer``) are optional, and the
tests that need them skip cleanly, naming the extra, when they are absent."""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# sys.modules[name] = None: importing it fails and importlib.util.find_spec says None,
# as if the package were not installed
WITHOUT = """
import sys
sys.modules["triton"] = sys.modules["playwright"] = None
import pytest
sys.exit(pytest.main(sys.argv[1:]))
"""


def test_triton_and_playwright_are_extras_that_dev_does_not_pull():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]

    def names(extra):
        return [req.split(">")[0].split(";")[0].strip() for req in extras[extra]]

    assert names("gpu") == ["triton"] and names("viewer") == ["playwright"]
    for extra in extras:
        if extra not in ("gpu", "viewer"):
            assert not {"triton", "playwright"} & set(names(extra)), extra


def test_their_tests_skip_cleanly_without_them():
    proc = subprocess.run(
        [sys.executable, "-c", WITHOUT, "tests/physics/test_triton.py",
         "tests/telemetry/test_screenshot.py", "-m", "slow or not slow", "-n", "0", "-q", "-rs",
         "-p", "no:cacheprovider"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "triton is not installed (pip install -e '.[gpu]')" in out
    assert "playwright is not installed (pip install -e '.[viewer]')" in out
    assert " passed" not in out and "error" not in out.lower(), out

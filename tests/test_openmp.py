"""Importing torchsoft first makes torch's OpenMP workers sleep between parallel regions."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def policy(code: str, **env) -> str:
    base = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, cwd=ROOT,
                         capture_output=True, text=True, check=True, timeout=120)
    return out.stdout.strip()


SHOW = "; import os, torchsoft; print(os.environ.get('OMP_WAIT_POLICY'), " \
       "torchsoft.openmp.TORCH_FIRST)"


def test_torchsoft_first_sets_passive_before_torch_loads_libgomp():
    assert policy("import sys" + SHOW + "; assert 'torch' in sys.modules") == "PASSIVE False"


def test_the_users_own_choice_wins():
    assert policy("pass" + SHOW, OMP_WAIT_POLICY="active") == "active False"


@pytest.mark.parametrize("script", ["evolve.py", "simulate.py", "replay.py", "analyze.py",
                                    "bench.py", "bench_genome.py", "profile_beam.py"])
def test_scripts_import_torchsoft_before_torch(script):
    """Each script's imports, in order, up to the first that loads torch."""
    code = f"""
import ast, sys
sys.path.insert(0, {str(ROOT / 'scripts')!r})
tree = ast.parse(open({str(ROOT / 'scripts' / script)!r}).read())
for node in tree.body:
    if isinstance(node, (ast.Import, ast.ImportFrom)):
        exec(compile(ast.Module([node], []), 'script', 'exec'))
    if 'torch' in sys.modules:
        break
import os
print(os.environ.get('OMP_WAIT_POLICY'))
"""
    assert policy(code) == "PASSIVE"


def test_torch_first_is_too_late_and_torchsoft_leaves_the_variable_alone():
    # libgomp has read its settings already: setting the variable now would only mislead
    assert policy("import torch" + SHOW) == "None True"

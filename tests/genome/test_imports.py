"""torchsoft.genome sits below body, control, physics and evolution: it imports none of them.

The rules that need a phenotype (viable initial bodies, retry until the phenotype
changes) live in torchsoft.variation, one floor up (shared/STYLE.md: imports point down).
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import torchsoft.genome

GENOME = Path(torchsoft.genome.__file__).parent
BELOW = ("torchsoft.types", "torchsoft.threads")  # what genome may import besides itself
ABOVE = ("torchsoft.body", "torchsoft.control", "torchsoft.physics", "torchsoft.evolution",
         "torchsoft.variation")


def _within(name: str, packages: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def test_importing_genome_loads_no_module_above_it():
    # `import torchsoft` itself loads the physics (the public surface), so a fresh
    # interpreter compares what `import torchsoft.genome` adds on top of it.
    code = ("import sys, json, torchsoft; before = set(sys.modules); import torchsoft.genome; "
            "print(json.dumps(sorted(m for m in set(sys.modules) - before "
            "if m.startswith('torchsoft'))))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    added = json.loads(out.splitlines()[-1])
    assert "torchsoft.genome.cppn" in added  # the check sees genome's own modules
    assert [m for m in added if _within(m, ABOVE)] == []
    assert [m for m in added if not _within(m, ("torchsoft.genome", *BELOW))] == []


def test_genome_sources_import_only_genome_types_and_threads():
    # The physics and control are already loaded by `import torchsoft`, so only the
    # sources show whether genome itself names them.
    found = []
    for path in sorted(GENOME.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            found += [(path.name, n) for n in names if n.startswith("torchsoft")
                      and not _within(n, ("torchsoft.genome", *BELOW))]
    assert len(list(GENOME.glob("*.py"))) >= 6
    assert found == []

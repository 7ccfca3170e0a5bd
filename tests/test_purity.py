"""The core is pure: importing it and running a solve imports neither torch nor zenoh."""

import json
import subprocess
import sys

CODE = """
import json, sys
from aicbba_daemon.core.generate import generate
from aicbba_daemon.solve import solve
scn = generate("uniform", 4, 10, 0)
for alg in ("cbba", "greedy", "icba", "prim", "exact"):
    solve(scn, alg, "H1")
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "zenoh", "typer", "matplotlib"))))
"""


def test_solving_never_imports_torch_or_zenoh():
    """A fresh interpreter that solves with every core algorithm has no torch, zenoh, typer or matplotlib loaded."""
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_core_modules_import_only_numpy_and_stdlib():
    """Every module of aicbba_daemon.core imports nothing beyond numpy, the stdlib and the core itself."""
    code = (
        "import sys, pkgutil, importlib, aicbba_daemon.core as c\n"
        "base = set(sys.modules)\n"
        "for m in pkgutil.iter_modules(c.__path__): importlib.import_module('aicbba_daemon.core.' + m.name)\n"
        "new = {n.split('.')[0] for n in set(sys.modules) - base}\n"
        "allowed = {'numpy', 'aicbba_daemon', 'cython_runtime'} | {n for n in new if n.startswith('_cython')}\n"
        "print(' '.join(sorted(new - set(sys.stdlib_module_names) - allowed)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == ""

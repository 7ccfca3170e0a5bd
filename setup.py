"""The one compiled part: the SGA kernel in C (aicbba_daemon/algorithms/_sga.c): the greedy
baseline and the selector's rollouts.

Optional: without a C compiler the build goes on and ``algorithms.sga`` uses its numpy kernel
(``algorithms.sga_numpy``), which assigns the same paths (slower; see docs/learned.md).

The packages are listed here too: the ``cli/`` folder installs as ``aicbba_cli`` (a top-level
``cli`` would clash with other distributions), which ``packages.find`` in pyproject.toml cannot
express. Everything else is in pyproject.toml.
"""

from setuptools import Extension, find_namespace_packages, setup

setup(
    packages=[*find_namespace_packages(include=["aicbba_daemon*"], exclude=["*.__pycache__"]), "aicbba_cli"],
    package_dir={"aicbba_cli": "cli"},
    ext_modules=[
        Extension(
            "aicbba_daemon.algorithms._sga",
            sources=["aicbba_daemon/algorithms/_sga.c"],
            # no fused multiply-add: the C must round exactly as numpy does
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        )
    ],
)

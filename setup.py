"""The one compiled part: the selector's SGA rollouts in C (aicbba_daemon/algorithms/_sga.c).

Optional: without a C compiler the build goes on and ``algorithms.rollouts`` uses its numpy
kernel, which assigns the same paths (slower; see docs/learned.md). Everything else is in
pyproject.toml.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "aicbba_daemon.algorithms._sga",
            sources=["aicbba_daemon/algorithms/_sga.c"],
            # no fused multiply-add: the C must round exactly as numpy does
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        )
    ]
)

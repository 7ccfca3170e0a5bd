"""The layout's size rule: no module of the package or the CLI over 400 lines (a module that
grows past it is split). The import layers are pyproject.toml's contract, checked by
``lint-imports`` in CI; ruff holds every function to complexity 15."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 400


def test_no_module_is_over_400_lines() -> None:
    sizes = {
        str(p.relative_to(ROOT)): len(p.read_text().splitlines())
        for folder in ("aicbba_daemon", "cli")
        for p in (ROOT / folder).rglob("*.py")
    }
    assert len(sizes) > 50  # the walk found the package
    assert {name: n for name, n in sizes.items() if n > MAX_LINES} == {}

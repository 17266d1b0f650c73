"""Every Python source of the project compiles without warnings (an invalid escape such as
``\\,`` in a docstring is a SyntaxWarning today and an error in a later Python)."""

import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_sources_compile_without_warnings():
    bad = []
    for path in sorted([*ROOT.glob("src/*/*/*.py"), *ROOT.glob("tests/**/*.py"), *ROOT.glob("tools/*.py")]):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                compile(path.read_text(), str(path), "exec")
            except SyntaxError as exc:
                bad.append(f"{path.relative_to(ROOT)}:{exc.lineno}: {exc.msg}")
    assert not bad, "\n".join(bad)


def test_test_files_have_unique_basenames():
    """pytest imports test modules by basename (no packages under tests/unit, tests/integration):
    two files of the same name stop the whole collection."""
    seen: dict[str, Path] = {}
    clashes = []
    for path in sorted(ROOT.glob("tests/**/test_*.py")):
        if path.name in seen:
            clashes.append(f"{seen[path.name].relative_to(ROOT)} and {path.relative_to(ROOT)}")
        seen.setdefault(path.name, path)
    assert not clashes, "; ".join(clashes)

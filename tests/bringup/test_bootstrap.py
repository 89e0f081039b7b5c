"""The set-up's bytecode step (bootstrap._compile_sources) on a throw-away source tree."""
import importlib.util
import os
from pathlib import Path

import bootstrap


def _tree(root: Path) -> Path:
    pkg = root / "src" / "pkg_a" / "pkg_a"
    (pkg / "sub").mkdir(parents=True)
    (root / "bringup" / "asv_bringup").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "good.py").write_text("X = 1\n")
    (pkg / "sub" / "deep.py").write_text("Y = 2\n")
    (pkg / "bad.py").write_text("def f(:\n")
    (root / "bringup" / "asv_bringup" / "tool.py").write_text("Z = 3\n")
    return pkg


def _cache(py: Path) -> Path:
    return Path(importlib.util.cache_from_source(str(py)))


def test_every_module_gets_its_cache_and_a_broken_one_does_not_stop_the_set_up(tmp_path, monkeypatch, capsys):
    pkg = _tree(tmp_path)
    monkeypatch.setattr(bootstrap, "REPO", tmp_path)
    monkeypatch.setattr(bootstrap, "PY_PACKAGES", ("pkg_a",))
    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")       # the caches are written all the same
    bootstrap._compile_sources()
    for py in (pkg / "__init__.py", pkg / "good.py", pkg / "sub" / "deep.py",
               tmp_path / "bringup" / "asv_bringup" / "tool.py"):
        assert _cache(py).is_file(), py
    assert not _cache(pkg / "bad.py").exists()
    err = capsys.readouterr().err
    assert "does not compile" in err and "src/pkg_a/pkg_a" in err


def test_only_a_changed_source_is_compiled_again(tmp_path, monkeypatch):
    pkg = _tree(tmp_path)
    (pkg / "bad.py").unlink()
    monkeypatch.setattr(bootstrap, "REPO", tmp_path)
    monkeypatch.setattr(bootstrap, "PY_PACKAGES", ("pkg_a",))
    bootstrap._compile_sources()
    good, deep = _cache(pkg / "good.py"), _cache(pkg / "sub" / "deep.py")
    old = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (good, deep)}
    (pkg / "good.py").write_text("X = 10\n")
    st = (pkg / "good.py").stat()
    os.utime(pkg / "good.py", ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))   # a later edit
    bootstrap._compile_sources()
    assert good.read_bytes() != old[good][0]                          # recompiled from the new source
    assert (deep.read_bytes(), deep.stat().st_mtime_ns) == old[deep]  # untouched

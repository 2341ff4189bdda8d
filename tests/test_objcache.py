"""The compiler wrapper that reuses Verilator runtime objects between builds."""

import sys

import pytest

from lanner.sim import objcache

# A stand-in compiler: writes its arguments into the -o file and counts its calls.
COMPILER = """#!{python}
import sys
from pathlib import Path
args = sys.argv[1:]
with open({log!r}, "a") as log:
    log.write("call\\n")
if "broken.cpp" in " ".join(args):
    sys.exit(3)
Path(args[args.index("-o") + 1]).write_text(" ".join(args))
"""


@pytest.fixture
def setup(tmp_path, monkeypatch):
    root = tmp_path / "verilator"
    (root / "include").mkdir(parents=True)
    (root / "include" / "verilated.cpp").write_text("int runtime;")
    (tmp_path / "model.cpp").write_text("int model;")
    log = tmp_path / "calls.log"
    compiler = tmp_path / "fake-c++"
    compiler.write_text(COMPILER.format(python=sys.executable, log=str(log)))
    compiler.chmod(0o755)
    monkeypatch.setenv("VERILATOR_ROOT", str(root))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)

    def calls():
        return len(log.read_text().splitlines()) if log.exists() else 0
    return root, str(compiler), calls


def test_a_runtime_object_is_compiled_once(setup, tmp_path):
    root, compiler, calls = setup
    command = [compiler, "-Os", "-c", "-o", "verilated.o", str(root / "include" / "verilated.cpp")]
    assert objcache.main(command) == 0
    first = (tmp_path / "verilated.o").read_text()
    (tmp_path / "verilated.o").unlink()
    assert objcache.main(command) == 0
    assert calls() == 1 and (tmp_path / "verilated.o").read_text() == first
    # Other flags are another object.
    assert objcache.main([compiler, "-O2", *command[2:]]) == 0
    assert calls() == 2


def test_other_sources_always_compile(setup):
    _, compiler, calls = setup
    for _ in range(2):
        assert objcache.main([compiler, "-c", "-o", "model.o", "model.cpp"]) == 0
    assert calls() == 2


def test_a_failed_compile_is_not_kept(setup, tmp_path):
    root, compiler, calls = setup
    (root / "include" / "broken.cpp").write_text("oops")
    command = [compiler, "-c", "-o", "broken.o", str(root / "include" / "broken.cpp")]
    assert objcache.main(command) == 3 and objcache.main(command) == 3
    assert calls() == 2 and not list((tmp_path / "cache").rglob("*.o"))

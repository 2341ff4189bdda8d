"""The mutation check: does the default test run catch deliberate bugs?

    python tests/mutate.py              # every mutant of tests/mutants.py, then the table
    python tests/mutate.py --list       # the mutants and their tests, nothing run
    python tests/mutate.py -k blob      # only mutants whose name contains "blob"

The checkout is copied once into a temporary folder (its ``.git``, virtual environments and
build outputs left out) and imported from there (``PYTHONPATH`` puts a ``lanner`` package of
the copy's folders before the editable install), so the checkout itself is never changed. For
each mutant the copy's file gets the mutation, the mutant's tests run with the default run's
options (``pyproject.toml``: no slow test; here one worker and ``-x``), and the file is put
back. Unmutated, those tests must pass first (else the check stops): a mutant counts as caught
only when its tests pass without it and fail with it (pytest's exit 1, or 2 when the mutant
breaks collection). A mutant whose text is not found exactly once stops the check before
anything runs. The copy has no ``../shared`` beside it, so what catches a mutant is what a
clean clone has. The runs have a cache folder of their own (:func:`private_cache`): a
mutant's gateware builds (the fast model) never enter the user's cache.

Prints one Markdown table row per mutant (the one in ``docs/testbenches.md``) and exits 1 when a
mutant of :data:`~mutants.MUTANTS` survives or one of :data:`~mutants.EQUIVALENT` is caught.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from mutants import EQUIVALENT, MUTANTS  # noqa: E402

PACKAGES = ("golden", "rtl", "sim", "bitstream", "host")
SKIP = shutil.ignore_patterns(".git", ".venv*", "build", ".ci-build", "lanner-out", "*.egg-info",
                              "__pycache__", ".pytest_cache", ".hypothesis")


def check_texts(mutants):
    """Stop unless every mutant's text occurs exactly once in its file."""
    for mutant in mutants:
        count = (REPO / mutant.file).read_text().count(mutant.old)
        if count != 1:
            sys.exit(f"mutate: {mutant.name}: its text occurs {count} times in {mutant.file}, "
                     f"not once")


def copy_checkout(root):
    """The checkout copied to ``root / "repo"``, importable as ``lanner`` from ``root / "site"``."""
    repo = root / "repo"
    shutil.copytree(REPO, repo, ignore=SKIP, symlinks=True)
    package = root / "site" / "lanner"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    for name in PACKAGES:
        (package / name).symlink_to(repo / name, target_is_directory=True)
    return repo, root / "site"


def private_cache(root):
    """A cache folder of the check's own (``XDG_CACHE_HOME`` of its runs): the user's finished
    fast models are linked in, so the unmutated gateware is not built again, while what a
    mutant builds stays in here and goes with the temporary folder. The user's cache, which
    other checkouts share, is never written."""
    shared = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "lanner" / "fast"
    cache = root / "cache"
    (cache / "lanner" / "fast").mkdir(parents=True)
    for entry in shared.glob("*"):
        if any(entry.glob("lib*.so")):
            (cache / "lanner" / "fast" / entry.name).symlink_to(entry, target_is_directory=True)
    return cache


def run_tests(repo, site, cache, tests):
    """pytest's exit status for ``tests`` in the copy, and the seconds taken."""
    env = dict(os.environ, PYTHONPATH=str(site), XDG_CACHE_HOME=str(cache))
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-n", "0",
                             "-p", "no:cacheprovider", *tests], cwd=repo, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return result.returncode, time.monotonic() - started


def check_copy_imports(repo, site):
    env = dict(os.environ, PYTHONPATH=str(site))
    where = subprocess.run([sys.executable, "-c", "import lanner.golden as g; print(g.__file__)"],
                           cwd=repo, env=env, capture_output=True, text=True).stdout.strip()
    if not where.startswith(str(site)):
        sys.exit(f"mutate: the copy is not what gets imported ({where})")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python tests/mutate.py",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("-k", dest="match", default="",
                        help="only mutants whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    args = parser.parse_args(argv)
    chosen = [(m, False) for m in MUTANTS if args.match in m.name]
    chosen += [(m, True) for m in EQUIVALENT if args.match in m.name]
    check_texts(m for m, _ in chosen)
    if args.list:
        for mutant, equivalent in chosen:
            print(f"{mutant.name}{' (equivalent)' if equivalent else ''}: {mutant.file}; "
                  f"{' '.join(mutant.tests)}")
        return 0
    with tempfile.TemporaryDirectory(prefix="lanner-mutate-") as temp:
        repo, site = copy_checkout(Path(temp))
        cache = private_cache(Path(temp))
        check_copy_imports(repo, site)
        for tests in dict.fromkeys(m.tests for m, _ in chosen):
            status, seconds = run_tests(repo, site, cache, tests)
            print(f"unmutated {' '.join(tests)}: exit {status} ({seconds:.0f} s)", file=sys.stderr)
            if status != 0:
                sys.exit(f"mutate: {' '.join(tests)} fail without a mutant (exit {status})")
        print("| mutant | file | tests run | result |\n|---|---|---|---|")
        wrong = 0
        for mutant, equivalent in chosen:
            path = repo / mutant.file
            original = path.read_text()
            path.write_text(original.replace(mutant.old, mutant.new))
            try:
                status, seconds = run_tests(repo, site, cache, mutant.tests)
            finally:
                path.write_text(original)
            caught = status in (1, 2)
            result = {0: "survives", 1: "caught", 2: "caught (collection fails)"}.get(
                status, f"error (pytest exit {status})")
            if equivalent:
                result += " (equivalent, proof in tests/mutants.py)"
            wrong += caught == equivalent or status not in (0, 1, 2)
            tests = " ".join(f"`{Path(t).name}`" if t.startswith("tests/") else t
                             for t in mutant.tests)
            print(f"| {mutant.name} | `{mutant.file}` | {tests} | {result} ({seconds:.0f} s) |",
                  flush=True)
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())

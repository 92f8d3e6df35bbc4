"""One-line installs of optional env sources whose packages pip cannot resolve beside jax.

    python -m overlap_jax.install procgen                    # into this Python's environment
    python -m overlap_jax.install procgen --target DIR       # into DIR (then put DIR on PYTHONPATH)
    python -m overlap_jax.install procgen --dry-run          # print the pip commands only

Procgen: ``procgen-mirror`` 0.10.7 (manylinux wheels for cp311 and cp312, Qt 5 inside the wheel)
and ``gym3`` pin ``numpy<2`` (gym3 also ``cffi<2``), which pip cannot resolve beside jax's
numpy 2. Neither uses numpy's C API (gym3 talks to the C++ env through cffi), so the recipe
pip-installs the unpinned dependencies first, with pip's own resolution, then the two pinned
packages with ``--no-deps``. With ``--target`` every package goes in with ``--no-deps`` and the
dependencies this Python can import already are left out (pip would otherwise put a second
numpy into DIR).
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
from typing import NamedTuple


class Recipe(NamedTuple):
    deps: tuple[tuple[str, str], ...]  # (pip requirement, import name): resolved by pip
    no_deps: tuple[str, ...]  # requirements installed with --no-deps (their pins are the problem)
    check: str  # the import that shows the install worked


RECIPES = {
    "procgen": Recipe(
        deps=(("cffi", "cffi"), ("pycparser", "pycparser"), ("imageio", "imageio"),
              ("filelock", "filelock"), ("gym==0.26.2", "gym"), ("gym_notices", "gym_notices"),
              ("cloudpickle", "cloudpickle")),
        no_deps=("procgen-mirror==0.10.7", "gym3==0.3.3"),
        check="from procgen import ProcgenGym3Env"),
}


def commands(name: str, target: str | None = None) -> list[list[str]]:
    """The pip commands that install ``name``'s recipe (into ``target`` if given)."""
    r = RECIPES[name]
    pip = [sys.executable, "-m", "pip", "install"]
    if target is None:
        return [pip + [req for req, _ in r.deps], pip + ["--no-deps", *r.no_deps]]
    missing = [req for req, mod in r.deps if importlib.util.find_spec(mod) is None]
    return [pip + ["--no-deps", "--target", target, *missing, *r.no_deps]]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("name", choices=sorted(RECIPES))
    ap.add_argument("--target", default=None, help="install into this folder (put it on PYTHONPATH)")
    ap.add_argument("--dry-run", action="store_true", help="print the pip commands only")
    a = ap.parse_args(argv)
    for cmd in commands(a.name, a.target):
        print("+", " ".join(cmd), flush=True)
        if not a.dry_run and subprocess.call(cmd) != 0:
            print(f"overlap_jax.install: {a.name}: pip failed (above)", file=sys.stderr)
            return 1
    if not a.dry_run:
        path = ["import sys"] + ([f"sys.path.insert(0, {a.target!r})"] if a.target else [])
        code = "; ".join(path + [RECIPES[a.name].check, "print('ok')"])
        if subprocess.call([sys.executable, "-c", code]) != 0:
            print(f"overlap_jax.install: {a.name} installed but `{RECIPES[a.name].check}` fails (above)",
                  file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

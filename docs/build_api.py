"""Build the API reference (docs/api.md) from the docstrings with pdoc.

    python docs/build_api.py [OUT]          # HTML in OUT (default docs/api/, not committed)

The submodules of a package with an ``__all__`` are listed explicitly: pdoc follows
``__all__``, which names the package's classes and functions but not its submodules.
"""

from __future__ import annotations

import pkgutil
import sys
from importlib import import_module
from pathlib import Path

PACKAGES = ("uav_perception_env", "controllers", "training")
ROOT = Path(__file__).resolve().parents[1]


def modules() -> list[str]:
    """The packages, and the public submodules (no leading underscore) of those with an ``__all__``
    (pdoc walks the others' submodules itself)."""
    names = []
    for package in PACKAGES:
        names.append(package)
        module = import_module(package)
        if hasattr(module, "__all__"):
            names += sorted(f"{package}.{m.name}" for m in pkgutil.iter_modules(module.__path__)
                            if not m.name.startswith("_"))
    return names


def build(out: Path) -> None:
    import pdoc

    pdoc.pdoc(*modules(), output_directory=out)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    build(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "api")

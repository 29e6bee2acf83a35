"""Write the parameter reference (docs/parameters.md) from the registry.

``python -m sitl.paramdoc [PATH]``; a test keeps the committed file in step.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sitl.fileio import atomic_write_text
from sitl.params import Param, registry

HEADER = """# Vehicle parameters

Every parameter of the simulated vehicle, in the order the MAVLink parameter protocol
serves them. Generated from the declarations next to the code that uses them
(`python -m sitl.paramdoc`); do not edit by hand.

| Name | Default | Range | Units | Description |
|---|---|---|---|---|
"""


def _fmt(v: float, p: Param) -> str:
    return str(int(v)) if p.integer else f"{v:g}"


def render() -> str:
    rows = []
    for p in registry():
        doc = p.doc.replace("|", "\\|")
        if p.values:
            doc += " (" + ", ".join(f"{k}: {v}" for k, v in p.values.items()) + ")"
        units = p.units.replace("|", "\\|")
        rows.append(
            f"| `{p.name}` | {_fmt(p.default, p)} | {_fmt(p.min, p)} … {_fmt(p.max, p)} "
            f"| {units} | {doc} |"
        )
    return HEADER + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m sitl.paramdoc", description="Write the parameter reference (Markdown)."
    )
    ap.add_argument("path", nargs="?", default="docs/parameters.md", help="output file")
    path = Path(ap.parse_args(argv).path)
    atomic_write_text(path, render())
    print(f"wrote {path} ({len(registry())} parameters)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

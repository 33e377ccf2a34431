"""The README's table of ``--json`` fields, generated from the JSON Schema of each command's
typed result (what ``nanopos schema`` prints), so the two never disagree.

    python docs/schema_table.py            # print the table
    python docs/schema_table.py --write    # replace it in README.md (between its markers)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from nanopos_cli.results import RESULTS, schema

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- json-fields: begin -->", "<!-- json-fields: end -->"


def _fields(s: dict, ref: str) -> str:
    props = s["$defs"][ref]["properties"] if ref in s.get("$defs", {}) else s["properties"]
    required = set((s["$defs"][ref] if ref in s.get("$defs", {}) else s).get("required", ()))
    return ", ".join(f"`{k}`" if k in required else f"`{k}`?" for k in props)


def table() -> str:
    rows = ["| command | result | fields (`?`: not always present) |", "|---|---|---|"]
    for command, types in RESULTS.items():
        s = schema(command)
        for t in types:
            if t.__name__ == "DryRun" and command != "pulse":
                continue
            name = "every `--dry-run`" if t.__name__ == "DryRun" else f"`{command}`"
            rows.append(f"| {name} | {t.__name__} | {_fields(s, t.__name__)} |")
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--write", action="store_true")
    text = table()
    if not ap.parse_args().write:
        print(text)
        return
    readme = ROOT / "README.md"
    old = readme.read_text(encoding="utf-8")
    a, b = old.index(BEGIN) + len(BEGIN), old.index(END)
    readme.write_text(old[:a] + "\n" + text + "\n" + old[b:], encoding="utf-8")


if __name__ == "__main__":
    main()

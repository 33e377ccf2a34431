"""The table of ``--json`` fields, generated from the JSON Schema of each command's typed
result (what ``nanopos schema`` prints), so the two never disagree: the docs site's "JSON
results" page holds it (docs/reference_pages.py builds that page).

    python docs/schema_table.py            # print the table
"""

from __future__ import annotations

from nanopos_cli.results import RESULTS, schema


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
    print(table())

if __name__ == "__main__":
    main()

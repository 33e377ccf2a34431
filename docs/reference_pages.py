"""The reference pages of the docs site, generated when the site is built (an MkDocs hook,
``hooks:`` in mkdocs.yml), so they always describe the nanopos that is installed:

- one page per command, from the typer app's click command tree (what ``--help`` prints:
  usage, help text, arguments, options with their defaults);
- the experiment spec and stage profile formats, from the pydantic models' JSON Schema;
- the ``--json`` results, from each command's typed result (what ``nanopos schema`` prints).

Nothing generated here is written into docs/: MkDocs adds the pages to the build.
``python docs/reference_pages.py OUT_DIR`` writes them as Markdown files instead, to read.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
COMMANDS_DIR = "reference/commands"
NAV_PLACEHOLDER = "reference/commands/index.md"

UNITS = {"length": "m", "time": "s", "force": "N", "stiffness": "N/m", "velocity": "m/s",
         "acceleration": "m/s^2", "rate": "Hz", "frequency": "Hz", "damping": "N s/m",
         "force_rate": "N/s", "fraction": "1", "angle": "rad", "mass": "kg",
         "resistance": "Ohm", "inductance": "H", "torque_constant": "N m/A",
         "emf_constant": "V s/rad", "voltage": "V", "dimensionless": "1"}


# ---------------------------------------------------------------- commands (click tree)

def command_tree():
    """The click group of the installed nanopos and its commands, in their --help order."""
    import typer

    from nanopos_cli.cli.app import app
    group = typer.main.get_command(app)
    return group, dict(group.commands)


def _md(text: str) -> str:
    return (text or "").replace("|", "\\|").replace("\n", " ").strip()


def command_page(name: str, command, group) -> str:
    # typer ships its own copy of click: the context and parameter classes are the command's
    parent = group.context_class(group, info_name="nanopos")
    ctx = command.context_class(command, info_name=name, parent=parent)
    usage = " ".join(command.collect_usage_pieces(ctx))
    params = command.get_params(ctx)          # with --help, as --help lists them
    lines = [f"# nanopos {name}", "", "```console", f"$ nanopos {name} {usage}".rstrip(), "```",
             "", (command.help or "").strip(), ""]
    arguments = [p for p in params if p.param_type_name == "argument"]
    options = [p for p in params if p.param_type_name == "option"]
    if arguments:
        lines += ["## Arguments", "", "| argument | help |", "|---|---|"]
        for p in arguments:
            record = p.get_help_record(ctx) if hasattr(p, "get_help_record") else None
            opts, help_text = record if record else (p.name, getattr(p, "help", ""))
            lines.append(f"| `{_md(opts)}` | {_md(help_text)} |")
        lines.append("")
    lines += ["## Options", "", "| option | help |", "|---|---|"]
    for p in options:
        record = p.get_help_record(ctx)
        if record is None:
            continue
        opts, help_text = record
        lines.append(f"| `{_md(opts)}` | {_md(help_text)} |")
    lines.append("")
    return "\n".join(lines)


def commands_index(group, commands) -> str:
    from nanopos_cli.cli.app import ROOT_OPTIONS
    lines = ["# Commands", "",
             "Every command of `nanopos`, generated from the command line itself: each page "
             "shows what `nanopos COMMAND --help` prints.", "",
             "Before the command, `nanopos` takes:", ""]
    lines += [f"- `{k}`: {v}" for k, v in ROOT_OPTIONS.items()]
    lines += ["", "| command | what it does |", "|---|---|"]
    for name, command in commands.items():
        short = command.get_short_help_str(limit=200)
        lines.append(f"| [`{name}`]({name}.md) | {_md(short)} |")
    lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------- specs and profiles (pydantic)

def _dimension(field) -> str | None:
    """The physical dimension a field's value is parsed in (its quantity validator's)."""
    import typing
    metadata = list(field.metadata)
    for arg in typing.get_args(field.annotation):
        metadata += list(getattr(arg, "__metadata__", ()))
    for m in metadata:
        func = getattr(m, "func", None)
        if func is not None:
            dim = inspect.getclosurevars(func).nonlocals.get("dimension")
            if dim:
                return dim
    return None


def _type(prop: dict) -> str:
    if "$ref" in prop:
        return prop["$ref"].rsplit("/", 1)[-1]
    if "const" in prop:
        return f"`{prop['const']}`"
    if "enum" in prop:
        return " \\| ".join(f"`{v}`" for v in prop["enum"])
    if "anyOf" in prop:
        return " or ".join(_type(p) for p in prop["anyOf"])
    if prop.get("type") == "array":
        return f"list of {_type(prop.get('items', {}))}"
    return prop.get("type", "any")


def _bounds(prop: dict) -> str:
    words = {"minimum": ">=", "maximum": "<=", "exclusiveMinimum": ">", "exclusiveMaximum": "<"}
    return ", ".join(f"{op} {prop[k]}" for k, op in words.items() if k in prop)


def model_table(model) -> list[str]:
    import json
    schema = model.model_json_schema()
    lines = ["| key | type | unit | default | bounds |", "|---|---|---|---|---|"]
    for name, field in model.model_fields.items():
        key = field.alias or name
        prop = schema["properties"].get(key, {})
        dim = _dimension(field)
        default = prop.get("default", "required" if field.is_required() else "")
        if isinstance(default, (dict, list)):
            default = json.dumps(default) if len(json.dumps(default)) < 60 else "(the table below)"
        lines.append(f"| `{key}` | {_type(prop)} | {UNITS.get(dim, dim or '')} | "
                     f"{_md(str(default)) if default != '' else ''} | {_bounds(prop)} |")
    return lines


def _nested(model) -> list:
    """The closed sub-models of a model, depth first, each once."""
    import pydantic
    seen, out = set(), []

    def walk(m):
        for field in m.model_fields.values():
            for t in _classes(field.annotation):
                if isinstance(t, type) and issubclass(t, pydantic.BaseModel) and t not in seen:
                    seen.add(t)
                    out.append(t)
                    walk(t)
    walk(model)
    return out


def _classes(annotation) -> list:
    import typing
    args = typing.get_args(annotation)
    return [annotation] if not args else [c for a in args for c in _classes(a)]


def spec_page() -> str:
    from nanopos_cli.config.campaign import CampaignSpec
    from nanopos_cli.config.experiments import SPEC_KINDS
    from nanopos_cli.config.profile import StageProfile
    lines = [(HERE / "reference" / "spec-intro.md").read_text(encoding="utf-8"), ""]
    done = {StageProfile}
    for kind, model in {**SPEC_KINDS, "campaign": CampaignSpec}.items():
        lines += [f"## `kind: {kind}`", "", (model.__doc__ or "").strip(), ""]
        lines += model_table(model) + [""]
        for sub in _nested(model):
            if sub in done or sub.__module__.endswith("profile"):
                continue
            done.add(sub)
            lines += [f"### {sub.__name__}", "", (sub.__doc__ or "").strip(), ""]
            lines += model_table(sub) + [""]
    return "\n".join(lines)


def profile_page() -> str:
    from nanopos_cli.config.profile import DraftProfile, StageProfile
    lines = [(HERE / "reference" / "profile-intro.md").read_text(encoding="utf-8"), "",
             "## StageProfile", "", (StageProfile.__doc__ or "").strip(), ""]
    lines += model_table(StageProfile) + [""]
    for sub in _nested(StageProfile):
        lines += [f"### {sub.__name__}", "", (sub.__doc__ or "").strip(), ""]
        lines += model_table(sub) + [""]
    lines += ["## DraftProfile", "", (DraftProfile.__doc__ or "").strip(), ""]
    lines += model_table(DraftProfile) + [""]
    return "\n".join(lines)


# ---------------------------------------------------------------- --json results

def _schema_table_module():
    spec = importlib.util.spec_from_file_location("nanopos_docs_schema_table",
                                                  HERE / "schema_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def results_page() -> str:
    from nanopos_cli.results import RESULTS, schema
    lines = ["# JSON results", "",
             "Every command's `--json` output is a typed result, checked against its JSON "
             "Schema before it is printed. `nanopos schema COMMAND` prints the schema; this page "
             "is generated from the same schemas.", "",
             _schema_table_module().table(), ""]
    for command, types in RESULTS.items():
        s = schema(command)
        for t in types:
            if t.__name__ == "DryRun" and command != "pulse":
                continue
            d = s.get("$defs", {}).get(t.__name__, s)
            title = "every `--dry-run`" if t.__name__ == "DryRun" else f"`{command}`"
            lines += [f"## {title}: {t.__name__}", "", _md(d.get("description", "")), "",
                      "| field | type | always | description |", "|---|---|---|---|"]
            required = set(d.get("required", ()))
            for key, prop in d.get("properties", {}).items():
                lines.append(f"| `{key}` | {_type(prop)} | {'yes' if key in required else ''} "
                             f"| {_md(prop.get('description', ''))} |")
            lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------- all pages, and the hooks

def pages() -> dict[str, str]:
    group, commands = command_tree()
    out = {f"{COMMANDS_DIR}/index.md": commands_index(group, commands)}
    for name, command in commands.items():
        out[f"{COMMANDS_DIR}/{name}.md"] = command_page(name, command, group)
    out["reference/spec.md"] = spec_page()
    out["reference/profile.md"] = profile_page()
    out["reference/results.md"] = results_page()
    return out


def _expand(nav):
    """The nav with the commands' placeholder replaced by one entry per command."""
    if isinstance(nav, list):
        return [_expand(item) for item in nav]
    if isinstance(nav, dict):
        return {k: _expand(v) for k, v in nav.items()}
    if nav == NAV_PLACEHOLDER:
        _, commands = command_tree()
        return [{"All commands": NAV_PLACEHOLDER}] + \
               [{name: f"{COMMANDS_DIR}/{name}.md"} for name in commands]
    return nav


def on_config(config, **_):
    if config.get("nav"):
        config["nav"] = _expand(config["nav"])
    return config


def on_files(files, config, **_):
    from mkdocs.structure.files import File
    for path, text in pages().items():
        files.append(File.generated(config, path, content=text))
    return files


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "site-reference")
    for path, text in pages().items():
        (out / path).parent.mkdir(parents=True, exist_ok=True)
        (out / path).write_text(text, encoding="utf-8")
        print(out / path)

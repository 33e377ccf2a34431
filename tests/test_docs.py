"""The user documents: the docs site builds with ``mkdocs build --strict``, its reference lists
every command and option the installed ``nanopos`` has, every ``$ nanopos ...`` line of the
README and the tutorials runs as written from an empty folder, and no user document tells the
history of its making.

How the examples run: each document's commands run in order, in one new empty folder, through
``bash`` with the installed console script first on PATH (so a glob such as
``runs/*-track-*/samples.parquet`` means what it means to a user). Before them, every code
block with a ``title="FILE"`` (the tutorials' "save this as FILE") is written into that
folder. A command ending in ``&`` is started in the background, the way the tutorial starts
``nanopos emulate``: the line after it in the document is the address it printed there, and
the address the emulator prints now replaces it in the document's later commands; the
emulator is stopped when the document is done.
"""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clirun import NANOPOS

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
EXAMPLE_DOCS = [ROOT / "README.md", *sorted((DOCS / "tutorials").glob("*.md"))]
HISTORY = re.compile(r"session|issue [0-9]", re.IGNORECASE)

# Words the serial protocol itself defines, which its specification must spell as the code
# does: the ``open`` reply's key (``session=``), the section check-device cites ("Sessions and
# the reply cache"), the check's name (``sessions``), and the emulator's ``--misread
# session-cache``. Only docs/protocol.md may hold them, and only in these forms.
PROTOCOL_WORDS = re.compile(r"session=\S*|Sessions and the reply cache|"
                            r"#sessions-and-the-reply-cache|`sessions`|session-cache")


def _user_documents() -> list[Path]:
    return [ROOT / "README.md", *sorted(p for p in DOCS.rglob("*") if p.is_file()
                                       and "__pycache__" not in p.parts
                                       and p.suffix != ".png")]


# ---------------------------------------------------------------- the site

@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    # from an empty folder: the installed nanopos_cli, never the checkout's, is documented
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
                        "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)],
                       capture_output=True, text=True, cwd=tmp_path_factory.mktemp("cwd"),
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


@pytest.mark.slow
def test_the_site_builds_strict(site):
    assert (site / "index.html").is_file()
    for page in ("reference/commands/position/index.html", "reference/spec/index.html",
                 "reference/profile/index.html", "reference/results/index.html",
                 "protocol/index.html", "physics/index.html", "diagnosis/index.html"):
        assert (site / page).is_file(), page


def _click_tree():
    import typer

    from nanopos_cli.cli.app import app
    group = typer.main.get_command(app)
    out = {}
    for name, command in group.commands.items():
        ctx = command.context_class(command, info_name=name,
                                    parent=group.context_class(group, info_name="nanopos"))
        opts = set()
        for p in command.get_params(ctx):
            if p.param_type_name == "option" and not getattr(p, "hidden", False):
                opts |= set(p.opts) | set(p.secondary_opts)
        out[name] = opts
    return out


@pytest.mark.slow
def test_the_reference_lists_every_command_and_option(site):
    import html
    tree = _click_tree()
    assert len(tree) >= 19
    index = html.unescape((site / "reference/commands/index.html").read_text(encoding="utf-8"))
    for name, opts in tree.items():
        assert f"{name}" in index, name
        page = site / "reference/commands" / name / "index.html"
        assert page.is_file(), f"no reference page for {name}"
        text = html.unescape(page.read_text(encoding="utf-8"))
        missing = sorted(o for o in opts if o not in text)
        assert not missing, f"{name}: the reference lacks {missing}"
        # and what --help prints, the reference prints: every option line of the help
        help_text = subprocess.run([NANOPOS, name, "--help"], capture_output=True, text=True,
                                   cwd=site).stdout
        for line in help_text.splitlines():
            m = re.match(r"\s+(--[\w-]+)", line)
            if m:
                assert m.group(1) in text, f"{name}: --help shows {m.group(1)}, the page not"


# ---------------------------------------------------------------- history words

def test_no_user_document_tells_its_history():
    found = []
    for path in _user_documents():
        text = path.read_text(encoding="utf-8", errors="replace")
        if path.name == "protocol.md":
            text = PROTOCOL_WORDS.sub("", text)
        found += [f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
                  for i, line in enumerate(text.splitlines(), 1) if HISTORY.search(line)]
    assert not found, "\n".join(found)


# ---------------------------------------------------------------- the examples

def _blocks(text: str):
    """(info string, lines) of every fenced code block."""
    for m in re.finditer(r"^```([^\n]*)\n(.*?)^```", text, re.MULTILINE | re.DOTALL):
        yield m.group(1), m.group(2).splitlines()


def _examples(path: Path):
    """The files a document asks to save, and its ``$ nanopos`` lines with the line shown
    after each (an address, for a command started in the background)."""
    files, commands = {}, []
    for info, lines in _blocks(path.read_text(encoding="utf-8")):
        title = re.search(r'title="([^"]+)"', info)
        if title:
            files[title.group(1)] = "\n".join(lines) + "\n"
        for i, line in enumerate(lines):
            if line.startswith("$ nanopos "):
                commands.append((line[2:].strip(), lines[i + 1] if i + 1 < len(lines) else ""))
    return files, commands


def _run_document(path: Path, cwd: Path) -> list[str]:
    files, commands = _examples(path)
    for name, text in files.items():
        (cwd / name).write_text(text, encoding="utf-8")
    env = dict(os.environ, PATH=str(Path(NANOPOS).parent) + os.pathsep + os.environ["PATH"],
               COLUMNS="100")
    background, addresses, failures = [], {}, []
    try:
        for command, shown in commands:
            for old, new in addresses.items():
                command = command.replace(old, new)
            if command.endswith("&"):
                proc = subprocess.Popen(["bash", "-c", f"exec {command[:-1].strip()}"], cwd=cwd,
                                        env=env, stdout=subprocess.PIPE,
                                        stderr=subprocess.DEVNULL, text=True,
                                        start_new_session=True)
                background.append(proc)
                address = proc.stdout.readline().strip()
                assert address, f"{path.name}: `{command}` printed no address"
                addresses[shown.strip()] = address
                continue
            t0 = time.perf_counter()
            r = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True,
                               text=True, timeout=300)
            if r.returncode != 0:
                failures.append(f"{path.name}: `{command}` exit {r.returncode} after "
                                f"{time.perf_counter() - t0:.1f} s: {r.stderr.strip()[-600:]}")
    finally:
        for proc in background:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
    return failures


def test_the_documents_have_examples():
    counts = {p.name: len(_examples(p)[1]) for p in EXAMPLE_DOCS}
    assert len(counts) >= 5 and all(counts.values()), counts


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLE_DOCS, ids=lambda p: p.name)
def test_every_example_runs_from_an_empty_folder(path, tmp_path):
    failures = _run_document(path, tmp_path)
    assert not failures, "\n".join(failures)

"""The documentation site's examples: each one executed or marked, never silently skipped.

A MkDocs hook (``hooks:`` in ``mkdocs.yml``) and a script. Every fenced ``python`` or
``bash`` block of a page of the site is one of

- executed when the site is built: ``exec="on"`` on its fence (markdown-exec runs it
  and shows its output below it; an exception or a non-zero exit code is a warning,
  which ``mkdocs build --strict`` turns into a failed build);
- a file of ``examples/tutorial-plugin/``: the line before it is
  ``<!-- file: PATH -->`` and ``tests/test_examples.py`` checks that it is that file;
- not executed, and says so: the line before it is ``<!-- not executed: REASON -->``
  (a study of minutes, a fragment of a class, a file the reader writes), which the
  site shows as "Not executed when the site is built: REASON.".

A block that is none of these is a warning, so the strict build fails on it.

The examples run in an empty temporary directory (what they write is removed after the
build) with ``formation`` of the building Python on ``PATH``.

The hook also writes the API reference of ``formation``'s exports: a page line
``<!-- formation exports -->`` becomes one mkdocstrings entry per name of
``formation/__init__.py``'s ``_EXPORTS`` (read from the source, not imported), so the
reference follows the exports; and it prints the Sphinx roles of the docstrings
(``:func:`name```) as code.

As a script, ``python scripts/check_docs_examples.py`` lists every block of the pages
under ``docs/`` with its status and exits with 1 if one is unmarked.
"""

from __future__ import annotations

import ast
import logging
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger("mkdocs.hooks.check_docs_examples")

FENCE = re.compile(r"^(?P<indent>\s*)(?P<ticks>`{3,})(?P<lang>[\w-]*)(?P<attrs>[^`]*)$")
MARK = re.compile(r"^(?P<indent>\s*)<!-- not executed: (?P<why>.+?) -->\s*$")
FILE = re.compile(r"^(?P<indent>\s*)<!-- file: (?P<path>\S+) -->\s*$")
EXEC = re.compile(r'\bexec="(on|1|true|yes)"')
CHECKED = ("python", "bash")
EXPORTS_MARK = "<!-- formation exports -->"
ROLE = re.compile(r":(?:py:)?(?:func|mod|class|meth|data|attr|exc|obj|const):<code>~?\.?([^<]*)</code>")

_counts = {"executed": 0, "file": 0, "not executed": 0}
_workdir: dict[str, str] = {}


def blocks(markdown: str):
    """Yield ``(line number, language, status, detail)`` of every fenced block of a page."""
    lines = markdown.split("\n")
    inside = None
    previous = ""
    for number, line in enumerate(lines, 1):
        match = FENCE.match(line)
        if inside is not None:
            if match and match["ticks"] == inside and not match["lang"] and not match["attrs"].strip():
                inside = None
            continue
        if match:
            inside = match["ticks"]
            lang = match["lang"]
            if lang in CHECKED:
                if EXEC.search(match["attrs"]):
                    yield number, lang, "executed", ""
                elif MARK.match(previous):
                    yield number, lang, "not executed", MARK.match(previous)["why"]
                elif FILE.match(previous):
                    yield number, lang, "file", FILE.match(previous)["path"]
                else:
                    yield number, lang, "unmarked", ""
            previous = line
            continue
        if line.strip():
            previous = line


def exports() -> dict[str, str]:
    """``formation``'s exports, name -> defining module, from ``formation/__init__.py``."""
    tree = ast.parse((ROOT / "formation" / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in targets):
                return ast.literal_eval(node.value)
    raise LookupError("formation/__init__.py has no _EXPORTS mapping")


def exports_reference() -> str:
    """One mkdocstrings entry per export; the errors link to their own page (api/errors.md)."""
    entries, errors = [], []
    for name, module in exports().items():
        if module == "formation.errors":
            errors.append(f"[`formation.{name}`][{module}.{name}]")
            continue
        entries.append(f"::: {module}.{name}\n    options:\n      heading: formation.{name}\n"
                       f"      toc_label: {name}\n")
    if errors:
        entries.append("## Errors\n\nExported, and documented with the others in "
                       "[formation.errors](errors.md): " + ", ".join(errors) + ".\n")
    return "\n".join(entries)


# -- the MkDocs hook ----------------------------------------------------------------------

def on_config(config):
    # the executed bash blocks call `formation`: the one installed beside this Python
    bindir = str(Path(sys.executable).parent)
    if bindir not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = bindir + os.pathsep + os.environ.get("PATH", "")
    os.environ.setdefault("MPLBACKEND", "Agg")
    for key in _counts:
        _counts[key] = 0
    return config


def on_pre_build(config):
    # the examples run in an empty directory of their own, so that what they write
    # (run directories, figures) is not left in the checkout
    _workdir["old"] = os.getcwd()
    _workdir["new"] = tempfile.mkdtemp(prefix="formation-docs-")
    os.chdir(_workdir["new"])


def _leave_workdir():
    if "old" in _workdir:
        os.chdir(_workdir.pop("old"))
        shutil.rmtree(_workdir.pop("new"), ignore_errors=True)


def on_page_markdown(markdown, page, config, files):
    where = page.file.src_uri
    if EXPORTS_MARK in markdown:
        markdown = markdown.replace(EXPORTS_MARK, exports_reference())
    for number, lang, status, _ in blocks(markdown):
        if status == "unmarked":
            log.warning(f"{where}:{number}: a {lang} block neither executed (exec=\"on\") nor "
                        f"marked (<!-- not executed: REASON --> on the line before it)")
        else:
            _counts[status] += 1

    def note(match):
        return (f"{match['indent']}*Not executed when the site is built: {match['why']}.*\n")

    def label(match):
        return (f"{match['indent']}*`examples/tutorial-plugin/{match['path']}` "
                f"(tests/test_examples.py checks that it is this block).*\n")

    lines = [MARK.sub(note, line) if MARK.match(line) else
             FILE.sub(label, line) if FILE.match(line) else line
             for line in markdown.split("\n")]
    return "\n".join(lines)


def on_page_content(html, page, config, files):
    return ROLE.sub(r"<code>\1</code>", html)


def on_build_error(error):
    _leave_workdir()


def on_post_build(config):
    _leave_workdir()
    log.info("examples: %(executed)d executed, %(not executed)d marked not executed, "
             "%(file)d tutorial files checked by tests/test_examples.py" % _counts)


# -- the script -----------------------------------------------------------------------------

def main() -> int:
    unmarked = 0
    for path in sorted((ROOT / "docs").rglob("*.md")):
        text = path.read_text(encoding="utf-8")
        for number, lang, status, detail in blocks(text):
            unmarked += status == "unmarked"
            print(f"{path.relative_to(ROOT)}:{number}  {lang:6}  {status}  {detail}")
    if unmarked:
        print(f"{unmarked} block(s) unmarked", file=sys.stderr)
    return 1 if unmarked else 0


if __name__ == "__main__":
    sys.exit(main())

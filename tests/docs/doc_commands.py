"""The commands that README.md and docs/*.md show, as a user would type them.

A command is a line of a fenced code block (untagged, ``sh``, ``bash``), or an inline
code span of README.md's prose, whose first word is a program of ours (``ev3bike``,
``python``/``python3`` and the virtual environment's). (The inline spans of docs/*.md name
commands and options in prose, ``ev3bike design --out``, and are not run.) A line with a
placeholder (``LOG``, ``MODEL``, ``[--option]``, ``a | b``, ``--out/--plot``) is a synopsis,
not a command.

What a command's comment promises is checked too: ``# -> PATH`` (the file exists after it)
and ``# "TEXT ..."`` (its output contains TEXT up to the ``...``).
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
PROGRAMS = ("ev3bike", "python", "python3", ".venv/bin/python", ".venv/bin/ev3bike", ".venv/bin/pip",
            "/usr/bin/time")
SHELL_TAGS = ("", "sh", "bash", "shell", "console")
#: a word in capitals standing for something the user fills in (LOG, MODEL, OTHER_LOG, PAGE.html)
PLACEHOLDER = re.compile(r"(?<![\w./=-])[A-Z][A-Z0-9_]*(?:\.\w+)?(?![\w-])")


class Command(object):
    def __init__(self, doc, line, text, inline):
        self.doc = doc
        self.line = line
        self.text = text
        self.inline = inline

    @property
    def where(self):
        return "%s:%d" % (self.doc.relative_to(ROOT), self.line)

    def __repr__(self):
        return "%s: %s" % (self.where, self.text)


def is_ours(text):
    first = text.split()[0] if text.split() else ""
    return first in PROGRAMS


def is_synopsis(text):
    code = re.sub(r"\s#.*$", "", text)            # a trailing comment is prose
    code = re.sub(r"'[^']*'|\"[^\"]*\"", "''", code)
    return (bool(re.search(r"\[-|\]\s|\s\|\s|--[\w-]+/--", code + " ")) or bool(PLACEHOLDER.search(code)))


def promises(text):
    """What the command's comment says it does: ``(files, output fragments)``."""
    m = re.search(r"\s#\s*(.*)$", text)
    if not m:
        return [], []
    comment = m.group(1)
    files = [f for f in re.findall(r"->\s*(\S+)", comment) if not re.search(r"[<*]", f)]
    said = [q.split("...")[0].rstrip() for q in re.findall(r'"([^"]+)"', comment)]
    return files, [s for s in said if s]


def commands(doc):
    """Every command of ``doc`` in the order it shows them (synopses included; see ``is_synopsis``)."""
    out = []
    lines = doc.read_text().splitlines()
    fence = None
    pending = None
    for i, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped.startswith("```"):
            fence = None if fence is not None else stripped[3:].strip().lower()
            pending = None
            continue
        if fence is not None:
            if fence not in SHELL_TAGS:
                continue
            if pending is not None:
                pending.text += " " + stripped.rstrip("\\").strip()
                if not stripped.endswith("\\"):
                    pending = None
                continue
            if is_ours(stripped):
                cmd = Command(doc, i, stripped.rstrip("\\").strip(), inline=False)
                out.append(cmd)
                if stripped.endswith("\\"):
                    pending = cmd
            continue
        if doc.name != "README.md":
            continue
        for span in re.findall(r"`([^`]+)`", line):
            if is_ours(span.strip()) and len(span.split()) > 1:
                out.append(Command(doc, i, span.strip(), inline=True))
    return out

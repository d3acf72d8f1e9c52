"""``gwmap scenarios``: what is built in, so an engineer can pick a SCENARIO name."""

from __future__ import annotations

from pathlib import Path

from ._common import _print_table, app


def _describe(path) -> str:
    """One-line description of a scenario file: its first comment, else its name."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ""
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("#"):
            s = s.lstrip("#").strip().rstrip(":")
            if s:
                return s
        elif s:
            break
    for line in text.splitlines():
        if line.startswith("name:"):
            return line.split(":", 1)[1].strip()
    return ""


@app.command()
def scenarios():
    """List the built-in scenarios (use a name wherever a SCENARIO is asked for)."""
    from ..scenario import builtin_scenarios

    rows = [(name, _describe(p), str(p)) for name, p in builtin_scenarios().items()]
    _print_table("Built-in scenarios", ("name", "description", "path"), rows)

"""The one page frame every HTML page of erl-audit shares (the report, the fleet index, the
sweep page): the jinja environment, the one stylesheet (``templates/style.css``), the one
sort/filter script (``templates/tables.js``) and the one Content-Security-Policy.

The policy allows exactly that stylesheet, the figures' SVG ``<style>`` (one constant,
:data:`reports.svg.SVG_STYLE`) and that script, each by its sha256: no ``unsafe-inline``,
no network. Every page is a jinja template extending ``base.html.j2`` with autoescaping
on, so a string from a log is escaped wherever it lands; SVG figures are built (and
escaped) by :mod:`reports.svg` and enter the page as one markup value.
"""

from __future__ import annotations

import base64
import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any

import jinja2
from markupsafe import Markup

from reports.svg import SVG_STYLE

TEMPLATES = Path(__file__).parent / "templates"

#: the one script: sorting of every ``table.sortable``, filters of the ``table.filterable``
SCRIPT = (TEMPLATES / "tables.js").read_text(encoding="utf-8")
#: the one stylesheet
STYLESHEET = (TEMPLATES / "style.css").read_text(encoding="utf-8")


def _sha(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


CSP = (
    f"default-src 'none'; style-src {_sha(STYLESHEET)} {_sha(SVG_STYLE)}; img-src data:; "
    f"script-src {_sha(SCRIPT)}; base-uri 'none'; form-action 'none'"
)

# the names the report tests know
_SORT_JS = SCRIPT


@lru_cache(maxsize=1)
def _env() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def compile_template(template: str) -> None:
    """Compile a page template into the environment's cache now (before forking workers
    that render it: each then skips the 0.1 s compile)."""
    _env().get_template(template)


def render_page(template: str, *, page_class: str, **context: Any) -> str:
    """Render one page template (extending ``base.html.j2``) in the shared frame."""
    return (
        _env()
        .get_template(template)
        .render(
            csp=CSP,
            css=Markup(STYLESHEET),
            script=Markup(SCRIPT),
            page_class=page_class,
            **context,
        )
    )

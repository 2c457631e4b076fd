"""The one page frame every HTML page of erl-audit shares (report, fleet index, sweep):
the jinja environment, the one stylesheet, the one sort/filter script and the one
Content-Security-Policy.
"""

from __future__ import annotations

import base64
import hashlib
from functools import lru_cache
from pathlib import Path

import jinja2

_SORT_JS = (
    "document.querySelectorAll('table.sortable th').forEach(function(th){"
    "th.addEventListener('click',function(){"
    "var tb=th.closest('table').tBodies[0];var i=Array.prototype.indexOf.call(th.parentNode.children,th);"
    "var asc=th.getAttribute('aria-sort')!=='ascending';"
    "th.parentNode.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});"
    "th.setAttribute('aria-sort',asc?'ascending':'descending');"
    "var rows=Array.prototype.slice.call(tb.rows);"
    "rows.sort(function(a,b){var x=a.cells[i].getAttribute('data-v')||a.cells[i].textContent;"
    "var y=b.cells[i].getAttribute('data-v')||b.cells[i].textContent;"
    "var nx=parseFloat(x),ny=parseFloat(y);var c=(!isNaN(nx)&&!isNaN(ny))?nx-ny:x.localeCompare(y);"
    "return asc?c:-c;});rows.forEach(function(r){tb.appendChild(r);});});});"
)


_SORT_JS_HASH = "sha256-" + base64.b64encode(hashlib.sha256(_SORT_JS.encode()).digest()).decode()


CSP = (
    "default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
    f"script-src '{_SORT_JS_HASH}'; base-uri 'none'; form-action 'none'"
)


@lru_cache(maxsize=1)
def _env() -> jinja2.Environment:
    loader = jinja2.FileSystemLoader(str(Path(__file__).parent / "templates"))
    return jinja2.Environment(
        loader=loader,
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )

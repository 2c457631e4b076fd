"""The layering of DESIGN §1, checked on the source: every import statement (module level or
inside a function) of every module, read with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path, package: str | None = None) -> set[str]:
    """Every module named by an import statement in ``path`` (relative imports resolved
    against ``package``, by default the one ``path`` lies in)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    if package is None:
        package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def modules_of(package: str) -> dict[str, set[str]]:
    return {
        p.relative_to(ROOT).as_posix(): imported_modules(p)
        for p in sorted((ROOT / package).rglob("*.py"))
    }


def _hits(imports: set[str], banned: tuple[str, ...]) -> set[str]:
    return {m for m in imports if any(m == b or m.startswith(b + ".") for b in banned)}


def test_imported_modules_reads_every_form(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import os\nfrom . import monitor\nfrom .app import cli\n"
        "def f():\n    import readers.routes\n    from reports import html\n",
        encoding="utf-8",
    )
    got = imported_modules(probe, package="erl_audit")
    assert {"os", "erl_audit.monitor", "erl_audit.app.cli", "readers.routes"} <= got
    assert "reports.html" in got
    assert _hits(got, ("readers", "reports", "erl_audit.app")) == {
        "erl_audit.app",
        "erl_audit.app.cli",
        "readers.routes",
        "reports",
        "reports.html",
    }


def test_core_never_imports_readers_reports_or_app() -> None:
    bad = {
        path: sorted(_hits(imps, ("readers", "reports", "erl_audit.app")))
        for path, imps in modules_of("erl_audit").items()
        if not path.startswith("erl_audit/app/")
    }
    assert {p: v for p, v in bad.items() if v} == {}


def test_readers_and_reports_never_import_the_app_or_each_other() -> None:
    bad = {
        p: sorted(_hits(i, ("reports", "erl_audit.app"))) for p, i in modules_of("readers").items()
    }
    bad |= {
        p: sorted(_hits(i, ("readers", "erl_audit.app"))) for p, i in modules_of("reports").items()
    }
    assert {p: v for p, v in bad.items() if v} == {}


def test_one_module_imports_rerun_and_only_reports_import_jinja2() -> None:
    everything = {**modules_of("erl_audit"), **modules_of("readers"), **modules_of("reports")}
    rerun = [p for p, i in everything.items() if _hits(i, ("rerun",))]
    assert len(rerun) == 1 and rerun[0].startswith("reports/"), rerun
    jinja = [p for p, i in everything.items() if _hits(i, ("jinja2", "markupsafe"))]
    assert jinja and all(p.startswith("reports/") for p in jinja), jinja


def test_public_api() -> None:
    import erl_audit
    from erl_audit import AuditConfig, AuditResult, DriveLog, audit
    from erl_audit.engine import audit as engine_audit

    assert audit is engine_audit and callable(audit)
    assert {"audit", "AuditConfig", "DriveLog", "AuditResult"} <= set(erl_audit.__all__)
    assert AuditConfig().tau_safe == 0.45
    assert AuditResult.__name__ == "AuditResult" and DriveLog.__name__ == "DriveLog"

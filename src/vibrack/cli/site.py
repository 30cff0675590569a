"""Commands of the site's people: operator logins and the day's block report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import app, fail, user_errors
from vibrack.cli.server import DB_OPTION, SITE_TZ_OPTION

#: an operator's password: asked twice, never echoed (or $VIBRACK_PASSWORD, for scripts)
PASSWORD_OPTION = typer.Option(
    prompt=True, hide_input=True, confirmation_prompt=True, envvar="VIBRACK_PASSWORD"
)
operators_app = typer.Typer(help="Operator logins for the dashboard.", no_args_is_help=True)
app.add_typer(operators_app, name="operators")


@operators_app.command("add")
def operators_add(
    name: Annotated[str, typer.Argument(help="operator name")],
    password: Annotated[str, PASSWORD_OPTION],
    role: Annotated[
        str, typer.Option(help="viewer (reads), operator (also acknowledges and commands), admin")
    ] = "operator",
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Add someone who may log in to the dashboard, with a role."""
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from sqlalchemy.exc import IntegrityError

        from vibrack.server.store import Store

        try:
            Store(db).add_operator(name, password, role)
        except IntegrityError:
            fail(f"operator {name!r} exists already")
        except ValueError as err:
            fail(str(err))
    typer.echo(f"added {role} {name}")


@app.command()
def report(
    block: Annotated[str, typer.Argument(help="block id")],
    out: Annotated[Path, typer.Option(help="folder for report.html, report.pdf, plan.png")] = Path(
        "out/report"
    ),
    day: Annotated[
        str | None, typer.Option(help="the site's day YYYY-MM-DD (default: all to date)")
    ] = None,
    site_tz: Annotated[str | None, SITE_TZ_OPTION] = None,
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """The day's report of a pour block: plan map, KPIs, alarm log, data quality, sign-off."""
    with user_errors("the report needs the server extra: pip install -e '.[server]'"):
        from vibrack.server.report import build_report, plan_map_png, report_html, report_pdf
        from vibrack.server.store import Store

        try:
            rep = build_report(Store(db), block, day, site_tz)
        except KeyError as err:
            fail(f"{err.args[0]}: list the blocks with the API (GET /api/v1/blocks)")
        except ValueError as err:
            fail(str(err))
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.html").write_text(report_html(rep))
        (out / "report.pdf").write_bytes(report_pdf(rep))
        (out / "plan.png").write_bytes(plan_map_png(rep))
    k = rep["kpis"]
    typer.echo(
        f"{block} {rep['day']}: {k['insertions']} insertions, {k['covered_pct']:.1f} % covered, "
        f"{k['missed_m2']:.1f} m² missed, {len(rep['alarms'])} alarms -> {out}/report.html, "
        "report.pdf, plan.png"
    )

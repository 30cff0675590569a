"""Commands that keep a site's records: list and remove blocks, list and rotate vehicle
tokens, list operators, change their passwords or remove them, export a block as CSV,
back the store up.  Every mistake is one ``error:`` line."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import app, fail, user_errors
from vibrack.cli.server import DB_OPTION, blocks_app, vehicles_app
from vibrack.cli.site import PASSWORD_OPTION, operators_app

NEEDS_SERVER = "the server needs its extra: pip install -e '.[server]'"


def _when(t_s: float | None) -> str:
    return "-" if t_s is None else datetime.fromtimestamp(t_s, UTC).strftime("%Y-%m-%d %H:%M UTC")


def _store(db: str):
    from vibrack.server.store import Store

    return Store(db)


@blocks_app.command("list")
def blocks_list(db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db") -> None:
    """Every block: id, name, corners, layer, when it was made."""
    with user_errors(NEEDS_SERVER):
        for b in _store(db).blocks():
            typer.echo(
                f"{b['id']}\t{b['name']}\t{len(b['outline_xy_m'])} corners\tlayer {b['layer']}"
                f"\t{_when(b.get('created_s'))}"
            )


@blocks_app.command("remove")
def blocks_remove(
    block_id: Annotated[str, typer.Argument(help="block id")],
    with_data: Annotated[
        bool, typer.Option("--with-data", help="also remove its insertions (back up first)")
    ] = False,
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Remove a block (refused while it has insertions, unless --with-data)."""
    with user_errors(NEEDS_SERVER):
        n = _store(db).remove_block(block_id, with_data)
    typer.echo(f"removed block {block_id}" + (f" and its {n} insertions" if n else ""))


@vehicles_app.command("list")
def vehicles_list(db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db") -> None:
    """Every vehicle: name, revoked or active, when it was registered (never a token)."""
    with user_errors(NEEDS_SERVER):
        for v in _store(db).vehicles():
            state = "revoked" if v["revoked"] else "active"
            typer.echo(f"{v['name']}\t{state}\t{_when(v['created_s'])}")


@vehicles_app.command("rotate")
def vehicles_rotate(
    name: Annotated[str, typer.Argument(help="vehicle name")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Give a vehicle a new token (printed once); the old one is refused within seconds."""
    with user_errors(NEEDS_SERVER):
        token = _store(db).rotate(name)
    typer.echo(token)


@operators_app.command("list")
def operators_list(db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db") -> None:
    """Every operator and when they were added."""
    with user_errors(NEEDS_SERVER):
        for o in _store(db).operators():
            typer.echo(f"{o['name']}\t{o['role'] or 'operator'}\t{_when(o['created_s'])}")


def _change_operator(name: str, change, done: str, db: str) -> None:
    """Run ``change(store)`` (False: no such operator; ValueError: a bad value), one line."""
    with user_errors(NEEDS_SERVER):
        try:
            found = change(_store(db))
        except ValueError as err:
            fail(str(err))
    if not found:
        fail(f"no operator {name!r} (vibrack operators list)")
    typer.echo(done)


@operators_app.command("passwd")
def operators_passwd(
    name: Annotated[str, typer.Argument(help="operator name")],
    password: Annotated[str, PASSWORD_OPTION],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Set an operator's password; their open sessions end."""
    _change_operator(
        name, lambda s: s.set_operator_password(name, password),
        f"password of {name} changed; their sessions ended", db,
    )  # fmt: skip


@operators_app.command("role")
def operators_role(
    name: Annotated[str, typer.Argument(help="operator name")],
    role: Annotated[str, typer.Argument(help="viewer, operator or admin")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Change what someone may do on the dashboard."""
    _change_operator(name, lambda s: s.set_operator_role(name, role), f"{name} is now {role}", db)


@operators_app.command("remove")
def operators_remove(
    name: Annotated[str, typer.Argument(help="operator name")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Remove an operator; their open sessions end."""
    _change_operator(name, lambda s: s.remove_operator(name), f"removed operator {name}", db)


@app.command("export")
def export(
    block: Annotated[str, typer.Argument(help="block id")],
    out: Annotated[
        Path, typer.Option(help="folder for BLOCK-insertions.csv and BLOCK-kpis.csv")
    ] = Path("."),
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """A block's insertions and KPIs as CSV files."""
    with user_errors(NEEDS_SERVER):
        from vibrack.server.block_state import SiteState
        from vibrack.server.export import insertions_csv, kpis_csv

        store = _store(db)
        if not store.has_block(block):
            fail(f"no block {block!r} (vibrack blocks list)")
        grid = SiteState(store).grid(block)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{block}-insertions.csv").write_text(insertions_csv(store, grid, block))
        (out / f"{block}-kpis.csv").write_text(kpis_csv(grid, block))
    typer.echo(f"wrote {out / f'{block}-insertions.csv'} and {out / f'{block}-kpis.csv'}")


@app.command("backup")
def backup_cmd(
    out: Annotated[Path, typer.Option(help="the backup file")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """A consistent copy of the store while the server runs (SQLite backup API, pg_dump).
    Restore: SQLite, copy the file back; PostgreSQL, pg_restore --clean --dbname URL FILE."""
    with user_errors(NEEDS_SERVER):
        from vibrack.server.export import backup

        path = backup(db, out)
    typer.echo(f"backed up {db.split('@')[-1]} to {path} ({path.stat().st_size} bytes)")


@app.command("broker-acl")
def broker_acl(
    out: Annotated[Path, typer.Option(help="the ACL file for Mosquitto's acl_file")],
    server_user: Annotated[
        str, typer.Option(help="the server's broker account")
    ] = "vibrack-server",
) -> None:
    """Write the broker ACL: each vehicle's account writes only vibrack/<its name>/...;
    the server's reads them all and writes their acks (docs/monitoring.md)."""
    from vibrack.server.broker import acl_text

    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(acl_text(server_user))
    typer.echo(f"wrote {out}: set each account's password with mosquitto_passwd")

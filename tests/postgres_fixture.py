"""A PostgreSQL server for the store tests and the store benchmark.

:func:`postgres_server` gives the server named by ``IMFURN_TEST_POSTGRES`` (a
``postgresql://`` URL of a database the tests may create schemas in; with
``IMFURN_TEST_POSTGRES_LOGIN`` a password login of role ``imfurn_pw``), or else starts a
throwaway one with the ``initdb`` / ``pg_ctl`` found on ``PATH`` or in Debian's
``/usr/lib/postgresql/<major>/bin``: its data folder and Unix socket in a temporary folder,
listening on 127.0.0.1 (a free port) for the password tests and nowhere else, run as the
``postgres`` user when we are root (``initdb`` refuses root).  Without either it returns None
and the PostgreSQL half of the tests is skipped with the reason.

Each test gets a schema of its own (:meth:`PostgresServer.fresh_url`): the URL's
``options=-csearch_path=...`` makes it the one the store's tables go into.
"""

from __future__ import annotations

import glob
import os
import secrets
import shutil
import socket
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

ENV = "IMFURN_TEST_POSTGRES"
#: optional: a login of role PASSWORD_ROLE with its password over TCP, for the password tests
LOGIN_ENV = "IMFURN_TEST_POSTGRES_LOGIN"
PASSWORD_ROLE = "imfurn_pw"  # a role that logs in with a password over TCP (own server only)


def find_pg_bin() -> Path | None:
    """The folder holding ``initdb`` and ``pg_ctl``, or None."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl", path=str(Path(found).parent)):
        return Path(found).resolve().parent
    for folder in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if (Path(folder) / "initdb").exists() and (Path(folder) / "pg_ctl").exists():
            return Path(folder)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class PostgresServer:
    """A server the tests may use: ``url`` its database; ``password_url`` (own server only) a
    TCP login with a password, for the wrong-credentials test."""

    url: str
    password_url: str | None = None
    folder: Path | None = None
    _run: list[str] = field(default_factory=list)
    _bin: Path | None = None

    def fresh_url(self, prefix: str = "t") -> str:
        """The URL of a new, empty schema in the server's database."""
        import psycopg

        schema = f"{prefix}_{secrets.token_hex(6)}"
        with psycopg.connect(self.url, autocommit=True) as con:
            con.execute(f'CREATE SCHEMA "{schema}"')
        sep = "&" if "?" in self.url else "?"
        return f"{self.url}{sep}options={quote(f'-csearch_path={schema}')}"

    def stop(self) -> None:
        if self.folder is None or self._bin is None:
            return
        subprocess.run(
            [
                *self._run,
                str(self._bin / "pg_ctl"),
                "-D",
                str(self.folder / "data"),
                "-m",
                "fast",
                "-w",
                "stop",
            ],
            capture_output=True,
            check=False,
        )
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder = None


def start_server(bin_dir: Path, *, fsync: bool = False) -> PostgresServer:
    """Start a throwaway server with the programs in ``bin_dir`` (``fsync`` off unless asked:
    the tests need no durability across a power cut); RuntimeError if it fails."""
    folder = Path(tempfile.mkdtemp(prefix="imfurn-pg-"))
    run: list[str] = []
    if os.geteuid() == 0:
        import pwd

        pw = pwd.getpwnam("postgres")
        os.chown(folder, pw.pw_uid, pw.pw_gid)
        run = ["runuser", "-u", "postgres", "--"]
    folder.chmod(0o700)
    port = _free_port()
    password = secrets.token_hex(8)
    pwfile = folder / "pw"
    pwfile.write_text(password + "\n")
    if run:
        os.chown(pwfile, pw.pw_uid, pw.pw_gid)
    data = folder / "data"
    steps = [
        [
            str(bin_dir / "initdb"),
            "-D",
            str(data),
            "-U",
            "postgres",
            "-E",
            "UTF8",
            "--locale=C",
            "--auth-local=trust",
            "--auth-host=scram-sha-256",
            f"--pwfile={pwfile}",
            "--no-sync",
        ],
        [
            str(bin_dir / "pg_ctl"),
            "-D",
            str(data),
            "-l",
            str(folder / "log"),
            "-w",
            "-o",
            f"-k {folder} -h 127.0.0.1 -p {port} -c fsync={'on' if fsync else 'off'} "
            "-c max_connections=60",
            "start",
        ],
    ]
    for cmd in steps:
        done = subprocess.run([*run, *cmd], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            log = (folder / "log").read_text() if (folder / "log").exists() else ""
            shutil.rmtree(folder, ignore_errors=True)
            raise RuntimeError(f"{cmd[0]} failed: {done.stderr.strip()} {log.strip()}")
    url = f"postgresql://postgres@/postgres?host={folder}&port={port}"
    server = PostgresServer(url=url, folder=folder, _run=run, _bin=bin_dir)
    import psycopg

    with psycopg.connect(url, autocommit=True) as con:
        con.execute(f"CREATE ROLE {PASSWORD_ROLE} LOGIN PASSWORD '{password}'")
        con.execute(f"GRANT ALL ON SCHEMA public TO {PASSWORD_ROLE}")
    server.password_url = f"postgresql://{PASSWORD_ROLE}:{password}@127.0.0.1:{port}/postgres"
    return server


def postgres_server() -> tuple[PostgresServer | None, str]:
    """The server to test against and, when there is none, why."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        return None, "psycopg is not installed (pip install 'imfurn[postgres]')"
    given = os.environ.get(ENV)
    if given:
        return PostgresServer(url=given, password_url=os.environ.get(LOGIN_ENV) or None), ""
    bin_dir = find_pg_bin()
    if bin_dir is None:
        return None, f"no PostgreSQL server: set {ENV} or install PostgreSQL (initdb, pg_ctl)"
    try:
        return start_server(bin_dir), ""
    except (RuntimeError, OSError) as exc:
        return None, f"could not start a PostgreSQL server: {exc}"


def raw_sql(location: str, sql: str, params: tuple = ()) -> list[tuple]:
    """Run ``sql`` (``?`` placeholders) on a store's database behind the store's back, in
    one committed transaction; the rows it returns."""
    if location.startswith("postgresql://"):
        import psycopg

        with psycopg.connect(location) as con:
            cur = con.execute(sql.replace("?", "%s"), params)
            return cur.fetchall() if cur.description else []
    import sqlite3

    con = sqlite3.connect(location)
    try:
        with con:
            cur = con.execute(sql, params)
            return cur.fetchall()
    finally:
        con.close()

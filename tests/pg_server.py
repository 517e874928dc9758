"""A throwaway PostgreSQL cluster for tests: initdb and pg_ctl on a temporary folder, a free
port on 127.0.0.1, trust authentication for its own superuser; removed by :meth:`stop`.

Run as root, the cluster belongs to the ``postgres`` user (PostgreSQL refuses to run as root),
as Debian's ``postgresql`` package creates it.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

USER = "tune"


def _binary(name: str) -> str:
    found = shutil.which(name) or next(
        iter(sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True)), None
    )
    if found is None:
        raise RuntimeError(f"{name} not found (apt-get install postgresql)")
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PostgresServer:
    def __init__(self, unused: Path | None = None) -> None:
        # Not under pytest's tmp_path: its parents are private to root, and the server runs
        # as the postgres user.
        self.folder = Path(tempfile.mkdtemp(prefix="pepper-mpc-pg-"))
        self.data = self.folder / "data"
        self.port = _free_port()
        self.databases: list[str] = []
        self._prefix: list[str] = []
        if os.geteuid() == 0:
            shutil.chown(self.folder, "postgres")  # KeyError/LookupError: no postgres user
            self._prefix = ["runuser", "-u", "postgres", "--"]

    def _run(self, *cmd: str, timeout: float = 120) -> None:
        done = subprocess.run(
            [*self._prefix, *cmd], capture_output=True, text=True, timeout=timeout, check=False
        )
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:]
            raise RuntimeError(f"{Path(cmd[0]).name} failed: {' '.join(tail)}")

    def start(self) -> None:
        try:
            self._run(_binary("initdb"), "-D", str(self.data), "-U", USER, "--auth=trust",
                      "-E", "UTF8", "--no-sync")  # fmt: skip
            options = f"-p {self.port} -c listen_addresses=127.0.0.1 -k {self.folder} -c fsync=off"
            self._run(_binary("pg_ctl"), "-D", str(self.data), "-l", str(self.folder / "log"),
                      "-o", options, "-w", "-t", "60", "start")  # fmt: skip
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise

    def _connect(self):
        import psycopg2

        conn = psycopg2.connect(host="127.0.0.1", port=self.port, user=USER, dbname="postgres")
        conn.autocommit = True
        return conn

    def create_database(self, name: str) -> str:
        """Create a database; returns its SQLAlchemy URL."""
        conn = self._connect()  # autocommit: CREATE DATABASE refuses a transaction block
        try:
            with conn.cursor() as cur:
                cur.execute(f'CREATE DATABASE "{name}"')
        finally:
            conn.close()
        self.databases.append(name)
        return f"postgresql+psycopg2://{USER}@127.0.0.1:{self.port}/{name}"

    def stop(self) -> None:
        try:
            if self.databases:
                conn = self._connect()
                try:
                    with conn.cursor() as cur:
                        for name in self.databases:
                            cur.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
                finally:
                    conn.close()
        finally:
            try:
                self._run(_binary("pg_ctl"), "-D", str(self.data), "-m", "fast", "-w", "stop")
            finally:
                shutil.rmtree(self.folder, ignore_errors=True)

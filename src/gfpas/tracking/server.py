"""`make tracking-server`: one MLflow tracking server for every process of a sweep.

A sqlite store is for one machine; jobs on several machines (or many processes) share a
server. This starts PostgreSQL on 127.0.0.1 with its data directory under the project's state
(`state/tracking-server/pg`, made by initdb on first use), then `mlflow server` on top of it
with `--serve-artifacts`, so runs' artifacts go through the server to
`state/tracking-server/artifacts` instead of onto each worker's own disk. Point every process
at it:

    export MLFLOW_TRACKING_URI=http://127.0.0.1:5001

PostgreSQL refuses to run as root: run as root, its commands run as the `postgres` user
(`--pg-user`), which then owns the data directory. Ctrl-C (or SIGTERM) stops both.

    python -m gfpas.tracking.server [--port 5001] [--pg-port 5433] [--root state/tracking-server]
"""

from __future__ import annotations

import argparse
import os
import pwd
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

# Debian's packages (the PostgreSQL this project was checked with); `pg_config` finds others.
DEFAULT_PG_BIN = Path("/usr/lib/postgresql/15/bin")
DATABASE = "mlflow"
ROLE = "gfpas"
# MLflow's client does not resend a create-run whose connection broke (the run may exist), so
# the server must not break connections a writer still uses. uvicorn's defaults can, on a
# loaded machine: a worker whose process gets no CPU for 5 s misses its supervisor's
# healthcheck and is killed with every connection it holds, and a connection idle for 5 s is
# closed, which resets a request sent just as it closes. A writer's create-run connection
# idles about that long while its run logs metrics on another, so 75 s narrows that race to
# writers idle 75 s (urllib3 sees a connection closed earlier and opens a new one).
# --timeout-worker-healthcheck needs uvicorn 0.37 (pyproject.toml).
UVICORN_OPTS = "--timeout-keep-alive 75 --timeout-worker-healthcheck 60"


def pg_bin() -> Path:
    """The directory of PostgreSQL's server binaries (initdb, pg_ctl)."""
    if (DEFAULT_PG_BIN / "initdb").exists():
        return DEFAULT_PG_BIN
    if shutil.which("pg_config"):
        found = subprocess.run(["pg_config", "--bindir"], capture_output=True, text=True)
        if found.returncode == 0 and (Path(found.stdout.strip()) / "initdb").exists():
            return Path(found.stdout.strip())
    if shutil.which("initdb"):
        return Path(shutil.which("initdb")).parent
    raise FileNotFoundError(
        "PostgreSQL's server binaries (initdb, pg_ctl) were not found in "
        f"{DEFAULT_PG_BIN}, through pg_config or on PATH: install PostgreSQL (Debian: "
        "apt-get install postgresql)"
    )


@dataclass
class TrackingServer:
    """PostgreSQL and an MLflow server over it, both on 127.0.0.1."""

    root: Path
    port: int = 5001
    pg_port: int = 5433
    pg_user: str = "postgres"
    workers: int = 2

    @property
    def data_dir(self) -> Path:
        return self.root / "pg"

    @property
    def uri(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def backend_store_uri(self) -> str:
        return f"postgresql://{ROLE}@127.0.0.1:{self.pg_port}/{DATABASE}"

    def _as_pg_user(self, command: list[str]) -> list[str]:
        if os.geteuid() != 0:
            return command
        return ["runuser", "-u", self.pg_user, "--", *command]

    def _pg(self, tool: str, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        command = self._as_pg_user([str(pg_bin() / tool), *args])
        result = subprocess.run(command, capture_output=True, text=True)
        if check and result.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{result.stdout}{result.stderr}")
        return result

    def start_database(self) -> None:
        """initdb on first use, then start PostgreSQL and create the store's database."""
        self.root.mkdir(parents=True, exist_ok=True)
        if os.geteuid() == 0:
            owner = pwd.getpwnam(self.pg_user)
            self.data_dir.mkdir(mode=0o700, exist_ok=True)
            os.chown(self.data_dir, owner.pw_uid, owner.pw_gid)
        if not (self.data_dir / "PG_VERSION").exists():
            # trust on 127.0.0.1 only: the server listens on no other address.
            self._pg("initdb", "-D", str(self.data_dir), "-U", ROLE, "--auth=trust", "-E", "UTF8")
        options = f"-p {self.pg_port} -c listen_addresses=127.0.0.1 -k {self.data_dir}"
        log = self.data_dir / "server.log"
        self._pg("pg_ctl", "-D", str(self.data_dir), "-o", options, "-l", str(log), "-w", "start")
        exists = self._pg(
            "psql", "-h", "127.0.0.1", "-p", str(self.pg_port), "-U", ROLE, "-d", "postgres",
            "-tAc", f"SELECT 1 FROM pg_database WHERE datname = '{DATABASE}'",
        )  # fmt: skip
        if exists.stdout.strip() != "1":
            self._pg("createdb", "-h", "127.0.0.1", "-p", str(self.pg_port), "-U", ROLE, DATABASE)

    def stop_database(self) -> None:
        self._pg("pg_ctl", "-D", str(self.data_dir), "-m", "fast", "-w", "stop", check=False)

    def start_mlflow(self) -> subprocess.Popen:
        """`mlflow server` over the database, artifacts proxied to the project's state. The
        schema is created here, once, before any job opens the store."""
        artifacts = self.root / "artifacts"
        artifacts.mkdir(parents=True, exist_ok=True)
        command = [
            sys.executable, "-m", "mlflow", "server",
            "--backend-store-uri", self.backend_store_uri,
            "--serve-artifacts", "--artifacts-destination", artifacts.resolve().as_uri(),
            "--host", "127.0.0.1", "--port", str(self.port), "--workers", str(self.workers),
            "--uvicorn-opts", UVICORN_OPTS,
        ]  # fmt: skip
        return subprocess.Popen(command, start_new_session=True)

    def wait_until_up(self, process: subprocess.Popen, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if process.poll() is not None:
                raise RuntimeError(f"mlflow server exited with code {process.returncode}")
            try:
                with urllib.request.urlopen(f"{self.uri}/health", timeout=2) as response:
                    if response.status == 200:
                        return
            except OSError:
                time.sleep(0.5)
        raise TimeoutError(f"mlflow server at {self.uri} did not answer within {timeout_s:.0f} s")


def stop(process: subprocess.Popen) -> None:
    """End the MLflow server and its workers (its own process group)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> None:
    from gfpas.tracking.store import project_root

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--root", type=Path, default=Path(project_root()) / "state" / "tracking-server"
    )
    parser.add_argument("--port", type=int, default=5001)
    parser.add_argument("--pg-port", type=int, default=5433)
    parser.add_argument("--pg-user", default="postgres", help="runs PostgreSQL when root")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    server = TrackingServer(args.root, args.port, args.pg_port, args.pg_user, args.workers)
    server.start_database()
    process = server.start_mlflow()
    # SIGTERM as Ctrl-C: both stop the server and the database below.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        server.wait_until_up(process)
        print(
            f"MLflow tracking server on {server.uri} (PostgreSQL on 127.0.0.1:{server.pg_port}, "
            f"data in {server.data_dir}). In every process of a sweep:\n"
            f"    export MLFLOW_TRACKING_URI={server.uri}\nCtrl-C stops it.",
            flush=True,
        )
        process.wait()
    except KeyboardInterrupt:
        pass
    finally:
        stop(process)
        server.stop_database()


if __name__ == "__main__":
    main()

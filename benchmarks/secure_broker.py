"""A private Mosquitto as a site runs it secured: TLS with a CA made here, an account per
client (password file), and the ACL of ``vibrack broker-acl``.  Used by the load
benchmark (``bench_ingest.py --secure``) and the broker-security tests.

    broker = SecureBroker(folder, {"vibrack-server": "pw", "v000": "pw0", ...})
    broker.start(); ...; broker.stop()

``broker.ca`` is the CA certificate clients verify against; ``broker.password_file(user)``
a file holding that account's password (as ``--mqtt-password-file`` takes it).
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import time
from pathlib import Path

OPENSSL, MOSQUITTO_PASSWD = shutil.which("openssl"), shutil.which("mosquitto_passwd")
MOSQUITTO = shutil.which("mosquitto") or (
    "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_ca_and_certificate(folder: Path) -> Path:
    """A CA (``ca.pem``) and a broker certificate for 127.0.0.1 / localhost signed by it
    (``server.pem``, ``server.key``) in ``folder``; returns the CA's path."""
    folder = Path(folder)

    def run(*args):
        subprocess.run([OPENSSL, *args], cwd=folder, check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=test-ca",
        "-keyout", "ca.key", "-out", "ca.pem")  # fmt: skip
    run("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=127.0.0.1",
        "-keyout", "server.key", "-out", "server.csr")  # fmt: skip
    (folder / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-days", "2", "-extfile", "san.cnf", "-out", "server.pem")  # fmt: skip
    return folder / "ca.pem"


class SecureBroker:
    """A TLS Mosquitto with ``accounts`` ({user: password}) and vibrack's ACL."""

    def __init__(self, folder: Path, accounts: dict[str, str]):
        from vibrack.server.broker import acl_text

        if None in (MOSQUITTO, OPENSSL, MOSQUITTO_PASSWD):
            raise RuntimeError("needs mosquitto, mosquitto_passwd and openssl")
        self.folder = Path(folder)
        self.ca = make_ca_and_certificate(self.folder)
        passwd = self.folder / "passwd"
        passwd.write_text("")
        for user, password in accounts.items():
            subprocess.run([MOSQUITTO_PASSWD, "-b", str(passwd), user, password], check=True)
            (self.folder / f"{user}.password").write_text(password + "\n")
        (self.folder / "acl").write_text(acl_text())
        self.port = free_port()
        self.conf = self.folder / "mosquitto.conf"
        f = self.folder
        self.conf.write_text(
            f"user root\nlistener {self.port} 127.0.0.1\ncafile {self.ca}\n"
            f"certfile {f / 'server.pem'}\nkeyfile {f / 'server.key'}\nallow_anonymous false\n"
            f"password_file {passwd}\nacl_file {f / 'acl'}\npersistence false\n"
            "max_queued_messages 100000\n"
        )
        self.proc = None

    def password_file(self, user: str) -> Path:
        return self.folder / f"{user}.password"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [MOSQUITTO, "-c", str(self.conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(0.5)

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(5)

"""A real Mosquitto broker for tests, on a free loopback port.

``Broker`` writes a config into a temporary folder and runs ``mosquitto -c`` in the
foreground. The config sets what matters for our tests deliberately:

* ``max_queued_messages`` - Mosquitto's default (1000) silently drops QoS 1 messages for a
  subscriber that falls behind; our tests count messages, so the bound is set high;
* ``persistence false`` - a restart loses everything, the worst case for reconnect tests;
* ``log_dest stdout`` captured into a file the test process opens itself, and ``user root``,
  so that Mosquitto started as root does not drop to the ``mosquitto`` user and then fail to
  read the config, password file or log in a private temporary folder.

``kill()`` / ``start()`` simulate a broker crash and restart on the same port. The ``broker``
fixture (tests/framework/conftest.py) is a started anonymous one; tests that need users, ACLs or
TLS build their own ``Broker``.
"""

from __future__ import annotations

import base64
import hashlib
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

MOSQUITTO_CANDIDATES = ("mosquitto", "/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto")


def mosquitto_binary() -> str | None:
    for c in MOSQUITTO_CANDIDATES:
        found = shutil.which(c) or (c if os.path.isfile(c) and os.access(c, os.X_OK) else None)
        if found:
            return found
    return None


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def write_password_file(path: Path, users: dict[str, str]) -> None:
    """A Mosquitto password file; ``mosquitto_passwd`` if present, else the $7$ format itself."""
    tool = shutil.which("mosquitto_passwd")
    path.write_text("")
    if tool:
        for user, password in users.items():
            subprocess.run([tool, "-b", str(path), user, password], check=True, capture_output=True)
        return
    lines = []
    for i, (user, password) in enumerate(users.items()):
        salt = hashlib.sha256(f"salt-{i}-{user}".encode()).digest()[:12]
        digest = hashlib.pbkdf2_hmac("sha512", password.encode(), salt, 101)
        lines.append(f"{user}:$7$101${base64.b64encode(salt).decode()}${base64.b64encode(digest).decode()}")
    path.write_text("\n".join(lines) + "\n")


class Broker:
    """One Mosquitto process under test control."""

    def __init__(
        self,
        folder: Path,
        *,
        users: dict[str, str] | None = None,
        port: int | None = None,
        max_queued_messages: int = 100_000,
        extra_config: str = "",
    ) -> None:
        binary = mosquitto_binary()
        if binary is None:
            pytest.skip("mosquitto is not installed (Debian package 'mosquitto')")
        self.binary = binary
        self.folder = folder
        self.folder.mkdir(parents=True, exist_ok=True)
        self.port = port or free_port()
        self._port_given = port is not None
        self.users = users
        self.config = folder / "mosquitto.conf"
        self.log = folder / "mosquitto.log"
        self._extra = (max_queued_messages, extra_config)
        self._write_config()
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0

    def _write_config(self) -> None:
        max_queued_messages, extra_config = self._extra
        users = self.users
        folder = self.folder
        lines = [
            f"listener {self.port} 127.0.0.1",
            "persistence false",
            "log_dest stdout",
            "log_type error",
            "log_type warning",
            "log_type notice",
            "log_type information",
            "user root",
            f"max_queued_messages {max_queued_messages}",
            "max_inflight_messages 0",
            "set_tcp_nodelay true",
        ]
        if users is not None:
            pw = folder / "passwords"
            write_password_file(pw, users)
            lines += ["allow_anonymous false", f"password_file {pw}"]
        else:
            lines.append("allow_anonymous true")
        if extra_config:
            lines.append(extra_config)
        self.config.write_text("\n".join(lines) + "\n")

    @property
    def url(self) -> str:
        return f"mqtt://127.0.0.1:{self.port}"

    def url_with(self, user: str, password: str) -> str:
        return f"mqtt://{user}:{password}@127.0.0.1:{self.port}"

    def start(self, timeout: float = 30.0) -> None:
        """Start the broker; it is up once it listens on its port (its own log says so: another
        test process's broker may hold a port chosen at the same time, then a new one is tried)."""
        for _ in range(5):
            if self._start(timeout):
                return
            if self._port_given or self.starts > 1:
                break
            self.port = free_port()  # the port was taken meanwhile (tests run in parallel)
            self._write_config()
        raise RuntimeError(f"mosquitto could not listen on {self.port}: {self.log.read_text()[-2000:]}")

    def _start(self, timeout: float) -> bool:
        if self.proc is not None and self.proc.poll() is None:
            return True
        log = open(self.log, "ab")  # noqa: SIM115 - handed to the child
        self.proc = subprocess.Popen(
            [self.binary, "-c", str(self.config)],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        log.close()
        self.starts += 1
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                if "Address already in use" in self.log.read_text(errors="replace"):
                    self.proc = None
                    return False
                raise RuntimeError(
                    f"mosquitto exited with {self.proc.returncode}: {self.log.read_text()[-2000:]}"
                )
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.2):
                    pass
            except OSError:
                time.sleep(0.02)
                continue
            # the port answers; it is ours if our broker is still running a moment later (one that
            # found the port taken by another test process's broker exits at once)
            time.sleep(0.2)
            if self.proc.poll() is None:
                return True
        raise RuntimeError(f"mosquitto did not listen on {self.port} within {timeout}s")

    def kill(self) -> None:
        """Crash the broker (SIGKILL): no clean disconnects, nothing persisted."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(5)
        self.proc = None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None

    def restart(self, down_for: float = 0.0) -> None:
        self.kill()
        if down_for:
            time.sleep(down_for)
        self.start()

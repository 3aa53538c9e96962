"""Fixtures: the real tactus-sim and tactusd, built by cargo, on an instance of their own."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("TACTUS_BIN_DIR", REPO / "target" / "release"))


class Proc:
    """A child process with its log; SIGTERM (then SIGKILL) on stop."""

    def __init__(self, name: str, args: list[str], log_dir: Path):
        self.name = name
        self.log = log_dir / f"{name}-{time.monotonic_ns()}.log"
        exe = BIN / name
        if not exe.exists():
            pytest.fail(f"{exe} is missing: build with `cargo build --release --workspace` first")
        with open(self.log, "wb") as f:
            self.p = subprocess.Popen([str(exe), *args], cwd=REPO, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=f)

    def stop(self, sig: int = signal.SIGTERM) -> int | None:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        return self.p.returncode

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")


class Stack:
    """tactus-sim and tactusd on one instance, with a config."""

    def __init__(self, instance: str, config: str, log_dir: Path, rate: float | None = None):
        self.instance, self.config, self.log_dir = instance, config, log_dir
        extra = ["--rate", str(rate)] if rate else []
        self.sim = Proc("tactus-sim", ["--config", config, "--instance", instance, *extra], log_dir)
        self.daemon = self.start_daemon()

    def start_daemon(self) -> Proc:
        return Proc("tactusd", ["--config", self.config, "--instance", self.instance], self.log_dir)

    def wait_connected(self, arm, timeout: float = 20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                s = arm.status()
                if s.state_seq > 0:
                    return s
            except Exception:  # noqa: BLE001 - not up yet
                pass
            time.sleep(0.05)
        raise AssertionError(f"no plant seen within {timeout} s:\n{self.daemon.log_text()}\n{self.sim.log_text()}")

    def stop(self):
        self.daemon.stop()
        self.sim.stop()


def instance_name(tag: str) -> str:
    return f"py-{tag}-{os.getpid()}"


@pytest.fixture
def iiwa(tmp_path):
    """The iiwa at 100 Hz (configs/iiwa7.toml) on its own instance."""
    stack = Stack(instance_name("iiwa"), "configs/iiwa7.toml", tmp_path)
    yield stack
    stack.stop()


@pytest.fixture
def planar(tmp_path):
    """The planar arm at 1 kHz (configs/planar4.toml) on its own instance."""
    stack = Stack(instance_name("planar"), "configs/planar4.toml", tmp_path)
    yield stack
    stack.stop()

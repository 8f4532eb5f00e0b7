"""Start `make lab`'s own JupyterLab server for a test, and run a notebook in one of its kernels.

The server is the lab target's recipe with only LAB_ARGS overridden, so its kernels get exactly the
environment the Makefile gives a student (issue #22); nothing of that environment is re-typed here.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import nbformat
import requests
from jupyter_client import BlockingKernelClient

ROOT = Path(__file__).resolve().parents[1]
OUTPUT_MSGS = {"stream", "display_data", "execute_result", "error"}


@dataclass(frozen=True)
class LabServer:
    """A running lab server: its base URL, its root folder and where it writes runtime files."""

    url: str
    root_dir: Path
    runtime_dir: Path
    log: Path
    api: requests.Session  # carries the server's XSRF cookie and header, as a browser would

    def log_tail(self, chars: int = 4000) -> str:
        """The end of the server's output, for failure messages."""
        return self.log.read_text(errors="replace")[-chars:] if self.log.exists() else ""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def lab_server(root_dir: Path, work: Path, timeout: float = 120.0) -> Iterator[LabServer]:
    """Run `make -s lab` on 127.0.0.1 without a token, serving root_dir, until the block ends.

    The child's environment exports MPLBACKEND=Agg (as a student's shell might, and as this test
    process does) and lacks MUJOCO_GL: the lab target itself must clear the one and set the other.
    Runtime, settings and workspace folders live under work/, away from the user's own.
    """
    port = free_port()
    runtime = work / "runtime"
    args = [
        "--no-browser",
        "--ip=127.0.0.1",
        f"--port={port}",
        "--ServerApp.port_retries=0",
        "--IdentityProvider.token=",
        f"--ServerApp.root_dir={root_dir}",
    ]
    if os.geteuid() == 0:  # containers and CI often run as root; jupyter refuses without this
        args.append("--allow-root")
    env = {
        **os.environ,
        "MPLBACKEND": "Agg",
        "JUPYTER_RUNTIME_DIR": str(runtime),
        "JUPYTERLAB_SETTINGS_DIR": str(work / "lab-settings"),
        "JUPYTERLAB_WORKSPACES_DIR": str(work / "lab-workspaces"),
    }
    env.pop("MUJOCO_GL", None)
    for name in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL"):  # a fresh `make lab`, not a sub-make of ours
        env.pop(name, None)
    log = work / "lab.log"
    cmd = ["make", "-s", "-C", str(ROOT), "lab", "LAB_ARGS=" + shlex.join(args)]
    server = LabServer(f"http://127.0.0.1:{port}", root_dir, runtime, log, requests.Session())
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        _wait_ready(server, proc, timeout)
        yield server
    finally:
        _stop(server, proc)


def _wait_ready(server: LabServer, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Poll the lab page until it answers (it sets the XSRF cookie); fail early if make exits."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"make lab exited with {proc.returncode}:\n{server.log_tail()}")
        with contextlib.suppress(requests.RequestException):
            if server.api.get(f"{server.url}/lab", timeout=10).ok:
                server.api.headers["X-XSRFToken"] = server.api.cookies.get("_xsrf", "")
                return
        time.sleep(0.5)
    raise TimeoutError(f"make lab did not answer within {timeout:.0f} s:\n{server.log_tail()}")


def _stop(server: LabServer, proc: subprocess.Popen[bytes]) -> None:
    """Shut the server down through its API; signal its process group if it lingers."""
    with contextlib.suppress(requests.RequestException):
        server.api.post(f"{server.url}/api/shutdown", timeout=10)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            proc.wait(timeout=20)
            return
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
    proc.wait(timeout=20)


@dataclass
class KernelRun:
    """A notebook as run in a lab kernel, with the outputs of code run before and after it."""

    notebook: nbformat.NotebookNode
    before: list[dict[str, Any]]
    after: list[dict[str, Any]]


def run_in_lab_kernel(
    server: LabServer, notebook: str, before: str = "", after: str = "", timeout: float = 300.0
) -> KernelRun:
    """Open notebook (relative to the server's root) in a server kernel, as JupyterLab does, run
    `before`, the notebook's code cells in order, then `after`; fail on the first cell's error.

    The kernel is started by the server through its sessions API (so it inherits the server's
    environment); the test talks to it over the connection file the server wrote.
    """
    reply = server.api.post(
        f"{server.url}/api/sessions",
        json={"path": notebook, "type": "notebook", "name": "", "kernel": {"name": "python3"}},
        timeout=60,
    )
    reply.raise_for_status()
    kernel_id = reply.json()["kernel"]["id"]
    client = BlockingKernelClient()
    client.load_connection_file(str(server.runtime_dir / f"kernel-{kernel_id}.json"))
    client.start_channels()
    try:
        client.wait_for_ready(timeout=120)
        first = _execute(client, before, timeout) if before else []
        nb = nbformat.read(server.root_dir / notebook, as_version=4)
        for index, cell in enumerate(nb.cells):
            if cell.cell_type != "code":
                continue
            cell.outputs = _execute(client, cell.source, timeout)
            errors = [o for o in cell.outputs if o["output_type"] == "error"]
            if errors:
                trace = "\n".join(errors[0]["traceback"])
                raise AssertionError(f"{notebook} cell {index} raised:\n{trace}")
        last = _execute(client, after, timeout) if after else []
        return KernelRun(nb, first, last)
    finally:
        client.stop_channels()
        with contextlib.suppress(requests.RequestException):
            server.api.delete(f"{server.url}/api/sessions/{reply.json()['id']}", timeout=30)


def _execute(client: BlockingKernelClient, code: str, timeout: float) -> list[dict[str, Any]]:
    """Run code in the kernel and collect its outputs as nbformat output dicts."""
    outputs: list[dict[str, Any]] = []

    def keep(msg: dict[str, Any]) -> None:
        if msg["header"]["msg_type"] in OUTPUT_MSGS:
            outputs.append(nbformat.v4.output_from_msg(msg))

    client.execute_interactive(code, timeout=timeout, output_hook=keep, allow_stdin=False)
    return outputs


def image_outputs(cell: nbformat.NotebookNode) -> int:
    """How many of a cell's outputs carry a PNG image."""
    return sum("image/png" in o.get("data", {}) for o in cell.get("outputs", []))


def makes_figure(cell: nbformat.NotebookNode) -> bool:
    """Whether a code cell draws a figure (Chapters 00, 02 and 07 show each one with plt.show())."""
    return cell.cell_type == "code" and "plt.show()" in cell.source

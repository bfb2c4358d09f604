"""``nox -s lab``'s server: a page of the book comes back as a notebook and runs through a kernel.

The slow test starts JupyterLab as the nox session does (in ``book/``, with ``book/_jupyter`` on
the config path) on a free port, asks the contents API for ``tphsmm_primer.md`` as a notebook
(jupytext's contents manager), starts a kernel through the REST API and executes every code cell
over the kernel's websocket, in order, failing on the first error.

Against a running server (e.g. ``nox -s lab -- --port 8899 --no-browser``)::

    python tests/test_lab.py http://127.0.0.1:8899 TOKEN tphsmm_primer.md
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _request(url: str, token: str, method: str = "GET", body: dict | None = None) -> dict:
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method,
                                 headers={"Authorization": f"token {token}",
                                          "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as resp:
        return json.loads(resp.read() or b"{}")


def wait_for_server(base: str, token: str, timeout: float = 120.0) -> float:
    """Seconds until ``/api/status`` answers (raises TimeoutError after ``timeout``)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        try:
            _request(f"{base}/api/status", token)
            return time.monotonic() - t0
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"no Jupyter server at {base} after {timeout:.0f} s")


def get_notebook(base: str, token: str, page: str) -> dict:
    """The contents model of ``page`` asked for as a notebook."""
    return _request(f"{base}/api/contents/{page}?type=notebook&content=1", token)


def run_notebook(base: str, token: str, nb: dict, page: str, timeout: float = 600.0) -> int:
    """Execute the code cells of ``nb`` in a fresh kernel of the server, in the page's folder;
    return the number of cells run. Raises RuntimeError with the traceback on a cell error."""
    import websocket

    kernel = _request(f"{base}/api/sessions", token, "POST",
                      {"path": page, "type": "notebook", "name": page,
                       "kernel": {"name": "python3"}})["kernel"]
    ws_url = base.replace("http", "ws", 1) + f"/api/kernels/{kernel['id']}/channels"
    ws = websocket.create_connection(ws_url, header=[f"Authorization: token {token}"],
                                     timeout=timeout)
    n = 0
    try:
        for cell in nb["cells"]:
            if cell["cell_type"] != "code":
                continue
            msg_id = uuid.uuid4().hex
            ws.send(json.dumps({
                "header": {"msg_id": msg_id, "msg_type": "execute_request", "username": "test",
                           "session": uuid.uuid4().hex, "version": "5.3"},
                "parent_header": {}, "metadata": {}, "channel": "shell",
                "content": {"code": cell["source"], "silent": False, "store_history": True,
                            "user_expressions": {}, "allow_stdin": False,
                            "stop_on_error": True}}))
            while True:  # until this request's execute_reply
                reply = json.loads(ws.recv())
                if reply.get("parent_header", {}).get("msg_id") != msg_id:
                    continue
                if reply["msg_type"] == "execute_reply":
                    content = reply["content"]
                    if content["status"] != "ok":
                        raise RuntimeError(f"cell {n} of {page} failed: "
                                           + "\n".join(content.get("traceback", [])))
                    break
            n += 1
    finally:
        ws.close()
        _request(f"{base}/api/kernels/{kernel['id']}", token, "DELETE")
    return n


def check_page(base: str, token: str, page: str) -> tuple[int, float]:
    """The page is served as a notebook and runs top to bottom: (code cells, seconds)."""
    model = get_notebook(base, token, page)
    assert model["type"] == "notebook", model["type"]
    assert model["content"]["nbformat"] == 4
    t0 = time.monotonic()
    n = run_notebook(base, token, model["content"], page)
    return n, time.monotonic() - t0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_lab_serves_a_page_as_a_notebook_and_runs_it(tmp_path):
    pytest.importorskip("jupyterlab")
    port, token = _free_port(), uuid.uuid4().hex
    env = {**os.environ, "JUPYTER_CONFIG_PATH": str(ROOT / "book" / "_jupyter"),
           "JUPYTER_RUNTIME_DIR": str(tmp_path), "MUJOCO_GL": "egl", "PYTHONHASHSEED": "0"}
    root = ["--allow-root"] if os.name == "posix" and os.geteuid() == 0 else []
    proc = subprocess.Popen([sys.executable, "-m", "jupyter", "lab", "--no-browser", *root,
                             f"--port={port}", f"--IdentityProvider.token={token}"],
                            cwd=ROOT / "book", env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        assert wait_for_server(base, token) < 120
        n, _ = check_page(base, token, "tphsmm_primer.md")
        assert n > 5
        # book/_jupyter's override is the default of JupyterLab's "Default Viewers" setting
        plugin = _request(f"{base}/lab/api/settings/@jupyterlab/docmanager-extension:plugin",
                          token)
        viewers = plugin["schema"]["properties"]["defaultViewers"]["default"]
        assert viewers["markdown"] == viewers["myst"] == "Jupytext Notebook"
    finally:
        proc.terminate()
        proc.wait(timeout=30)


if __name__ == "__main__":
    url, tok, name = sys.argv[1:4]
    print(f"server answered in {wait_for_server(url, tok):.1f} s")
    cells, seconds = check_page(url, tok, name)
    print(f"{name}: served as a notebook, {cells} code cells run in {seconds:.1f} s")

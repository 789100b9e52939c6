"""Session-wide test settings: offline hubs and a private, machine-local ROS graph; SmolLM2 loaded once
per session, in process and behind a local OpenAI-compatible server."""

import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# Discovery traffic must never leave this machine; a random domain keeps parallel runs apart.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))


import pytest  # noqa: E402 - after the environment above, which must come before any hub import
import requests  # noqa: E402


@pytest.fixture(scope="session")
def smollm2_lm():
    """SmolLM2-135M-Instruct in process (``compare.lm.LocalLM``), loaded once per test session: the same
    object the language-planner rows of ``deder compare`` use in this process (``LMSettings().load()``)."""
    from deder_training.compare.row_harness import LMSettings

    return LMSettings().load()


HEALTH_TIMEOUT_S = 240.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="session")
def served_smollm2(tmp_path_factory):
    """``transformers serve --host 127.0.0.1 --port P "<dir>:<file>.gguf"``, one per test session (the
    openai teacher's and the LM client's tests share it); yields (base_url, model)."""
    from deder_training.teachers.local_teacher import smollm2_gguf_path

    gguf = smollm2_gguf_path()
    model = f"{gguf.parent}:{gguf.name}"
    port = _free_port()
    cli = Path(sys.executable).with_name("transformers")
    log = tmp_path_factory.mktemp("serve") / "serve.log"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "TRANSFORMERS_VERBOSITY": "error"}
    with open(log, "w") as sink:
        proc = subprocess.Popen([str(cli), "serve", "--host", "127.0.0.1", "--port", str(port), model],
                                stdout=sink, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + HEALTH_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                pytest.fail(f"transformers serve exited with {proc.returncode}:\n{log.read_text()[-2000:]}")
            try:
                if requests.get(f"http://127.0.0.1:{port}/health", timeout=2).status_code == 200:
                    break
            except requests.RequestException:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"/health not ready after {HEALTH_TIMEOUT_S} s:\n{log.read_text()[-2000:]}")
            time.sleep(0.5)  # polling interval while waiting on a condition, not a fixed wait
        yield f"http://127.0.0.1:{port}/v1", model
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()

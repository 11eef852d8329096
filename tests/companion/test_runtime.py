"""companion.runtime: Zenoh's runtimes for a companion process, unless the environment says."""

from __future__ import annotations

import subprocess
import sys

from companion.runtime import ONE_WORKER, ZENOH_RUNTIME_ENV, apply_zenoh_runtime
from companion.settings import CompanionSettings


def test_the_setting_goes_into_an_environment_without_one() -> None:
    env: dict[str, str] = {}
    assert apply_zenoh_runtime(ONE_WORKER, env) == ONE_WORKER
    assert env == {ZENOH_RUNTIME_ENV: ONE_WORKER}


def test_the_environments_own_value_wins_and_none_leaves_zenohs_defaults() -> None:
    env = {ZENOH_RUNTIME_ENV: "(rx: (worker_threads: 1))"}
    assert apply_zenoh_runtime(ONE_WORKER, env) == "(rx: (worker_threads: 1))"
    assert env == {ZENOH_RUNTIME_ENV: "(rx: (worker_threads: 1))"}
    empty: dict[str, str] = {}
    assert apply_zenoh_runtime(None, empty) is None and empty == {}


def test_a_companion_defaults_to_one_worker() -> None:
    assert CompanionSettings(uav_id=1, sensor="camera").zenoh_runtime == ONE_WORKER


def test_zenoh_runs_on_one_worker_with_the_setting() -> None:
    # a fresh process: Zenoh reads the variable when its first session opens. A new thread
    # bears its parent's name ("python") until it has run far enough to name itself, which
    # on a loaded machine can be after the listing: list until only the main thread is
    # still "python" (10 s at most)
    code = (
        "import os, json, threading, time, zenoh\n"
        "from companion.runtime import apply_zenoh_runtime, ONE_WORKER\n"
        "apply_zenoh_runtime(ONE_WORKER)\n"
        "c = zenoh.Config(); c.insert_json5('scouting/multicast/enabled', 'false')\n"
        "c.insert_json5('listen/endpoints', json.dumps(['tcp/127.0.0.1:0']))\n"
        "s = zenoh.open(c); pub = s.declare_publisher('a/b'); pub.put(b'x')\n"
        "deadline = time.monotonic() + 10.0\n"
        "while True:\n"
        "    names = sorted(open(f'/proc/self/task/{t}/comm').read().strip()\n"
        "                   for t in os.listdir('/proc/self/task'))\n"
        "    if names.count('python') <= 1 or time.monotonic() > deadline:\n"
        "        break\n"
        "    time.sleep(0.01)\n"
        "print(json.dumps(names)); s.close()\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True, env={"PATH": "/usr/bin:/bin",
                                                      "PYTHONPATH": ":".join(sys.path)})
    names = out.stdout.strip().splitlines()[-1]
    assert '"app-0"' in names
    assert not any(f'"{rt}-' in names for rt in ("rx", "tx", "acc", "net")), names

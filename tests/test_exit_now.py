"""cli.exit_now where C's stdio cannot be flushed through ``ctypes.CDLL(None)``.

On Windows ``ctypes.CDLL(None)`` raises TypeError (there is no "the program itself"
library to open); exit_now has then run the exit handlers already, so it must fall
back to the interpreter's own exit: the command's exit status, each handler once,
no traceback.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CODE = ("import atexit, ctypes, sys\n"
        "def refuse(*args, **kwargs):\n"
        "    raise {error}('no C library to open by None')\n"
        "ctypes.CDLL = refuse\n"
        "atexit.register(lambda: print('exit handler ran'))\n"
        "sys.argv = ['snakeocp'] + sys.argv[1:]\n"
        "from snakeocp.cli import main\n"
        "sys.exit(main())\n")


@pytest.mark.parametrize("error", ["TypeError", "OSError", "AttributeError"])
def test_no_c_flush_falls_back_to_the_usual_exit(tmp_path, error):
    env = dict(os.environ, SNAKEOCP_CACHE_DIR=str(tmp_path / "cache"))
    for argv, status in ((["cache", "info", "--json"], 0),
                         (["simulate", "--model", "complex", "--t-final", "-1"], 2)):
        done = subprocess.run([sys.executable, "-c", CODE.format(error=error), *argv],
                              capture_output=True, text=True, env=env, timeout=60)
        assert done.returncode == status, done.stderr
        assert "Traceback" not in done.stderr, done.stderr
        assert done.stdout.splitlines().count("exit handler ran") == 1, done.stdout

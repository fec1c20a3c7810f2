"""The command line's error mapping (cli.main)."""

from __future__ import annotations

import subprocess
import sys

from aerospline import cli


def test_closed_pipe_ends_quietly():
    """`aerospline schema | head -c 1`: exit 1 with nothing on stderr, not 'Broken pipe'."""
    code = ("import sys\nfrom aerospline import cli\n"
            "class Pipe:\n"
            "    def write(self, s): raise BrokenPipeError(32, 'Broken pipe')\n"
            "    def flush(self): pass\n"
            "sys.stdout = Pipe()\nsys.exit(cli.main(['schema']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr == ""


def test_bad_input_is_one_line_exit_2(capsys, tmp_path):
    """A missing input file is a one-line error with exit code 2."""
    assert cli.main(["check", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]

"""The `iw` entry point: help works, unknown verbs fail with a usage error."""

from __future__ import annotations

import subprocess
import sys

from pipeline.cli import main


def test_help_lists_verbs(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "Interaction Warping" in out


def test_unknown_verb_is_usage_error(capsys):
    assert main(["no-such-verb"]) == 2


def test_console_script_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline", "--help"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "Usage" in proc.stdout

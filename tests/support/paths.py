"""Paths of the repository, for tests that read shipped files or run ``hri`` in a subprocess."""

from __future__ import annotations

import sys
from pathlib import Path

#: The repository root (the working directory of every ``hri`` subprocess).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: The shipped activity scripts.
ACTIVITY_SCRIPTS = REPO_ROOT / "activity_scripts"
#: The paper's job interview, the script most runs use.
INTERVIEW = ACTIVITY_SCRIPTS / "job_interview.yaml"
#: Test data: ``tests/data``.
DATA_DIR = REPO_ROOT / "tests" / "data"
#: Scripts with one mistake each, and the messages they must give.
BROKEN_SCRIPTS = DATA_DIR / "broken_scripts"
#: The decision-service flooder, run as a script (``python tests/support/flood.py ...``).
FLOOD_SCRIPT = REPO_ROOT / "tests" / "support" / "flood.py"
#: ``hri`` in a child process (this interpreter, this checkout).
HRI = [sys.executable, "-m", "framework.cli.main"]

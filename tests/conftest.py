"""Suite-wide test settings.

* matplotlib renders off-screen (Agg);
* ``HRI_DATA_DIR`` points at a per-session temporary folder (one per xdist worker) unless the
  caller set one, so tests never read or write the user's real model cache;
* every script the loader accepts during the suite (shipped scripts and every script a test
  writes) must also validate against the JSON Schema ``hri schema`` generates, read as an editor
  reads it (YAML 1.2): the loader and the schema come from one grammar, and this keeps them
  agreeing on every script the tests know;
* hypothesis draws the same examples on every run (profile ``suite``; ``HYPOTHESIS_PROFILE=explore``
  for a wider, fresh search).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Property-based tests draw the same examples on every run (no example database, a fixed seed):
# the suite passes or fails the same way each time; HYPOTHESIS_PROFILE=explore searches afresh.
settings.register_profile("suite", derandomize=True, database=None)
settings.register_profile("explore", max_examples=2000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "suite"))
if "HRI_DATA_DIR" not in os.environ:
    os.environ["HRI_DATA_DIR"] = tempfile.mkdtemp(prefix="hri-test-data-")
    os.environ["_HRI_TEST_OWNS_DATA_DIR"] = "1"
if os.environ.get("_HRI_TEST_OWNS_DATA_DIR") and os.environ.get("PYTEST_XDIST_WORKER"):
    # each xdist worker inherits the controller's folder: give it one of its own below it, so
    # workers never bootstrap the same model cache at the same time
    worker_dir = Path(os.environ["HRI_DATA_DIR"]) / os.environ["PYTEST_XDIST_WORKER"]
    worker_dir.mkdir(exist_ok=True)
    os.environ["HRI_DATA_DIR"] = str(worker_dir)
    os.environ.pop("_HRI_TEST_OWNS_DATA_DIR")


@pytest.fixture(autouse=True, scope="session")
def _accepted_scripts_match_the_schema() -> Iterator[None]:
    from framework.dsl import loader
    from tests.support.schema_check import load_yaml12, schema_errors

    original = loader._load

    def load_and_check(path: str | Path) -> tuple[Any, list[Any]]:
        script, problems = original(path)
        if script is not None and not problems:
            for file in (script.file, *(s.file for s in script.includes.values())):
                errors = schema_errors(load_yaml12(file))
                assert not errors, (
                    f"{file}: the loader accepts this script but the generated JSON "
                    f"Schema rejects it: {errors}"
                )
        return script, problems

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loader, "_load", load_and_check)
        yield

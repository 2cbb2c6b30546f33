"""Suite-wide test settings.

* matplotlib renders off-screen (Agg);
* ``HRI_DATA_DIR`` points at a per-session temporary folder unless the caller set one, so tests
  never read or write the user's real model cache.
"""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
if "HRI_DATA_DIR" not in os.environ:
    os.environ["HRI_DATA_DIR"] = tempfile.mkdtemp(prefix="hri-test-data-")

"""Byte-deterministic safetensors writer (sorted metadata and tensor names).

The safetensors package orders `__metadata__` entries arbitrarily, so files it
writes differ from run to run; this writer makes regenerated goldens identical.
Files are ordinary safetensors (read them with the safetensors package). The one
copy is the Python package's converter (`python/atppnet_wgpu/_convert.py`), loaded
here by path.
"""

from __future__ import annotations

import importlib.util
import os

_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                     "python", "atppnet_wgpu", "_convert.py")
_spec = importlib.util.spec_from_file_location("atppnet_wgpu_convert", _PATH)
_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mod)
save = _mod.save

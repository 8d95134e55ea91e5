"""tools/spelcheck/spelcheck.py (a stand-alone script, not part of the package) as a module for the tests."""

import importlib.util
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[1] / "tools" / "spelcheck"


def _load():
    if "spelcheck" in sys.modules:
        return sys.modules["spelcheck"]
    spec = importlib.util.spec_from_file_location("spelcheck", TOOL / "spelcheck.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["spelcheck"] = module  # before exec: its dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


spelcheck = _load()

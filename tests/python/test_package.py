"""The package surface: explicit re-exports, docs, typing markers and stubs."""

from __future__ import annotations

import doctest
import importlib.resources
import subprocess
import sys

import pytest

import handfit
import handfit._handfit as native
import handfit.batch


def test_all_names_are_exported_and_documented() -> None:
    # The native module's names, and the Python layer's (handfit.batch).
    assert sorted(handfit.__all__) == sorted(native.__all__ + handfit.batch.__all__)
    for name in handfit.__all__:
        obj = getattr(handfit, name)
        if name != "__version__":
            assert obj.__doc__, f"{name} has no docstring"


def test_module_docstring_example_runs() -> None:
    failures, tried = doctest.testmod(handfit, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0


def test_typing_markers_are_installed() -> None:
    files = importlib.resources.files("handfit")
    assert files.joinpath("py.typed").is_file()
    assert files.joinpath("_handfit.pyi").is_file()


def test_stubs_match_the_extension() -> None:
    pytest.importorskip("mypy")
    done = subprocess.run([sys.executable, "-m", "mypy.stubtest", "handfit._handfit"], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr

"""The tests' view of the compiled kernels (delaycons._native): whether a machine without them is
excused (no C compiler, so the install left the optional extension out) or broken."""
from __future__ import annotations

import shutil
import sysconfig

import pytest


def compiler() -> str:
    """The C compiler the interpreter builds extensions with."""
    return (sysconfig.get_config_var("CC") or "cc").split()[0]


def skip_without_compiler() -> None:
    """Skip the calling test where no C compiler is on the machine."""
    if shutil.which(compiler()) is None:
        pytest.skip(f"no C compiler ({compiler()}): the install leaves the compiled kernels out")


def require_built() -> None:
    """Skip without a compiler; fail where one is at hand and the extension is still missing."""
    from delaycons import native

    if not native.built():
        skip_without_compiler()
        pytest.fail("the compiled kernels (delaycons._native) are not built, though a C compiler is at hand")

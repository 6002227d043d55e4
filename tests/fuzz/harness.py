"""What both atheris harnesses share: run the fuzzer, seeded from a corpus folder when no
corpus is named on the command line."""

from __future__ import annotations

import sys
from collections.abc import Callable

import atheris


def fuzz(test_one_input: Callable[[bytes], None], seed_corpus: Callable[[], str]) -> None:
    argv = list(sys.argv)
    if not any(not a.startswith("-") for a in argv[1:]):
        argv.append(seed_corpus())
    atheris.Setup(argv, test_one_input)
    atheris.Fuzz()

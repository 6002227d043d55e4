"""Coverage-guided fuzzing of every swarm message decoder with atheris (optional, not in CI).

    .venv/bin/pip install atheris
    .venv/bin/python -m tests.fuzz.atheris_messages -atheris_runs=200000 [CORPUS_DIR ...]

The first input byte picks the decoder, the rest is the payload. Property: a decoder raises
DecodeError or returns a message whose re-encoding decodes again; any other exception is a
finding (atheris stops and writes the crashing input). Without a corpus, the encodings of
tests/unit/swarm/test_messages.py's samples seed one in a temporary folder.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import atheris

from tests.fuzz.harness import fuzz

with atheris.instrument_imports():
    from swarm.messages import (
        Assignment,
        Clock,
        Cmd,
        DecodeError,
        Event,
        JoinRequest,
        Message,
        Odom,
        Peer,
        Scan,
        Telemetry,
        Truth,
    )

DECODERS: list[type[Message]] = [
    Odom,
    Cmd,
    Scan,
    Peer,
    Telemetry,
    Truth,
    Clock,
    Event,
    JoinRequest,
    Assignment,
]


def test_one_input(data: bytes) -> None:
    if not data:
        return
    cls = DECODERS[data[0] % len(DECODERS)]
    try:
        msg = cls.decode(data[1:])
    except DecodeError:
        return
    assert type(msg).decode(msg.encode()).encode() == msg.encode()


def _seed_corpus() -> str:
    from tests.fakes.messages import SAMPLES

    folder = Path(tempfile.mkdtemp(prefix="atheris-messages-"))
    for i, msg in enumerate(SAMPLES):
        (folder / f"seed{i}").write_bytes(bytes([DECODERS.index(type(msg))]) + msg.encode())
    return str(folder)


def main() -> None:
    fuzz(test_one_input, _seed_corpus)


if __name__ == "__main__":
    main()

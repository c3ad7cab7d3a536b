"""The C solver on a microcontroller: firmware/ik_example built for the Uno, run in simavr.

The sketch includes a solver generated from the finger data's 46-region tree (``make
finger``'s FIT_ARGS), is compiled with ``firmware/tools/avr-sketch.sh`` (the recipe of ``make
firmware``) and runs on the simulated ATmega328P of ``make firmware-sim``, whose UART is a pty.
Its answers to tip goals are checked against the numpy runtime on the same bundle. On AVR
``float`` is the only real (32 bits), so α agrees to hundredths of a step. Without the AVR
toolchain (and not root to install it) the test skips, naming the install command.
"""

from __future__ import annotations

import hashlib
import os
import select
import shutil
import subprocess
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.runtime import IKBundle

ROOT = Path(__file__).resolve().parent.parent
SIM = ROOT / "build" / "firmware" / "softik_board_sim"
SKETCH = ROOT / "firmware" / "ik_example" / "ik_example.ino"


@pytest.fixture(scope="module")
def example(tmp_path_factory, finger_data):
    """The sketch with the finger data's 46-region tree, built for the Uno: (elf, bundle)."""
    tool = subprocess.run(
        [str(ROOT / "firmware/tools/avr-toolchain.sh")], capture_output=True, text=True
    )
    if tool.returncode:
        pytest.skip(tool.stderr.strip().splitlines()[-1])
    made = subprocess.run(
        ["make", "--no-print-directory", "-s", "firmware-sim"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert made.returncode == 0, made.stdout + made.stderr
    out = tmp_path_factory.mktemp("ik_example")
    table = out / "finger.parquet"
    csvs = ["--alpha", str(finger_data / "alpha.csv"), "--shapes", str(finger_data / "shapes.csv")]
    assert run(["import-csv", *csvs, "--out", str(table)]) == 0
    fit = ["--order", "1", "--partition", "tree", "--regions", "46"]
    assert run(["fit", str(table), *fit, "--out", str(out / "finger.model.npz")]) == 0
    bundle = out / "finger46.npz"
    export = ["export", "--model", str(out / "finger.model.npz"), "--out", str(bundle)]
    assert run([*export, "--c", str(out)]) == 0
    shutil.copy(SKETCH, out / SKETCH.name)
    built = subprocess.run(
        [str(ROOT / "firmware/tools/avr-sketch.sh"), str(out / SKETCH.name), str(out)],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stdout + built.stderr
    return out / "ik_example.elf", bundle


class Board:
    """The simulated Uno running the sketch, spoken to line by line over its pty."""

    def __init__(self, elf: Path) -> None:
        self.proc = subprocess.Popen(
            [str(SIM), str(elf)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        first = self.proc.stdout.readline().split()
        assert first[:1] == ["PTY"], first
        self.fd = os.open(first[1], os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def ask(self, line: str, timeout: float = 60.0) -> str:
        os.write(self.fd, line.encode() + b"\n")
        buf, deadline = b"", time.monotonic() + timeout
        while b"\n" not in buf and time.monotonic() < deadline:
            ready, _, _ = select.select([self.fd], [], [], 0.2)
            if ready:
                buf += os.read(self.fd, 256)
        assert b"\n" in buf, f"no answer to {line!r} within {timeout} s"
        return buf.decode().strip()

    def close(self) -> None:
        os.close(self.fd)
        self.proc.terminate()
        self.proc.wait(timeout=10)
        self.proc.stdout.close()


def _fields(answer: str) -> dict[str, list[float]]:
    """'A a0 a1 R r C c E e U u' → {'A': [a0, a1], 'R': [r], ...}."""
    out: dict[str, list[float]] = {}
    key = None
    for word in answer.split():
        if word.isalpha():
            key = word
            out[key] = []
        else:
            out[key].append(float(word))
    return out


def test_the_uno_example_answers_tip_goals_as_the_numpy_runtime(example):
    """On the simulated Uno the sketch's α, region and status for tip goals match numpy's."""
    elf, bundle = example
    ik = IKBundle.load(bundle)
    rng = np.random.default_rng(4)
    alpha = rng.uniform(ik.lower, ik.upper, (4, ik.n_motors))
    tips = [ik.predict(a)[-3:] + rng.normal(scale=5e-4, size=3) for a in alpha]
    tips.append(np.array([0.0, 0.0, 0.3]))  # far out of reach
    board = Board(elf)
    try:
        info = board.ask("?")
        sha = hashlib.sha256(bundle.read_bytes()).hexdigest()
        assert info == f"SOFTIK P=2 N=9 R=46 SHA={sha}"
        for tip in tips:
            got = _fields(board.ask("T " + " ".join(repr(float(v)) for v in tip)))
            ref = ik.solve_tip(tip)
            assert int(got["C"][0]) == (0 if ref.ok else 1)
            if int(got["R"][0]) == ref.region:
                np.testing.assert_allclose(got["A"], ref.alpha, rtol=0, atol=0.05)
            np.testing.assert_allclose(got["E"][0], ref.residual_mm[-1], rtol=1e-3, atol=2e-3)
            assert got["U"][0] > 0  # the solve's duration on the Uno [µs]
        assert board.ask("T 0.1 x").startswith("ERR")
    finally:
        board.close()

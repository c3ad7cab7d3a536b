"""Flash, RAM and stack of the generated C solver on microcontroller targets (``make boards``).

For each bundle (the finger data's 46-region tree, the 148-region tree, the most that data
supports, and a 400-region tree of the smooth two-tendon finger of ``tests/problems.py``) the
solver is exported with :func:`~pipeline.runtime.ccode.generate.c_solver_source` and, for each
target, compiled with its cross compiler at ``-Os`` with function sections, beside a ``main``
that solves one goal, and linked against the target's C library and libm:

* flash = ``.text`` + ``.data`` (+ ``.rodata``) of the linked program, RAM = ``.data`` + ``.bss``
  (``size -A``, Berkeley layout); the solver's own part is the same of ``softik_ik.o`` alone;
* stack = the deepest call chain of ``softik_ik_solve`` in the object: each function's frame
  from ``-fstack-usage``, the calls from the object's relocations (``objdump -dr``; function
  sections give every call one), library calls (sqrt, soft-float helpers) not included.

Targets: ATmega328P (Uno) and ATmega2560 (Mega) with avr-gcc (float = double = 32 bits there,
tables in flash by PROGMEM); Cortex-M0+ (RP2040), Cortex-M4F (Teensy 3.x, single-precision FPU)
and Cortex-M7 (Teensy 4, double-precision FPU) with arm-none-eabi-gcc and newlib-nano; RV32IMC
(ESP32-C3) with riscv64-unknown-elf-gcc and picolibc. The toolchains come from
``firmware/tools/avr-toolchain.sh`` and ``firmware/tools/board-toolchains.sh`` (Debian packages,
installed with apt-get as root).

Usage: ``python firmware/tools/board_sizes.py [OUT_DIR]``; prints a Markdown table.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from pipeline.export import export_bundle  # noqa: E402
from pipeline.models.fit import FitConfig, FitData, fit_model  # noqa: E402
from pipeline.runtime.ccode.generate import HEADER, SOURCE, c_solver_source  # noqa: E402

MAIN = r"""#include "softik_ik.h"
volatile softik_real sink;
int main(void)
{
    softik_real goal[SOFTIK_N], alpha[SOFTIK_P], objective;
    int i, region;
    for (i = 0; i < SOFTIK_N; ++i) goal[i] = (softik_real)(0.01 * i) + sink;
    sink = (softik_real)softik_ik_solve(goal, 0, alpha, &objective, &region) + alpha[0] + objective;
    softik_ik_predict(alpha, goal);
    sink = goal[0];
    for (;;) {
    }
}
"""


@dataclass(frozen=True)
class Target:
    """A microcontroller and the compile line for it."""

    board: str
    cc: str
    flags: tuple[str, ...]
    libc: tuple[str, ...]  # compile and link: the C library's specs
    link: tuple[str, ...]  # link only
    real: str  # "float" or "double" (softik_real)

    @property
    def prefix(self) -> str:
        return self.cc.removesuffix("gcc")


_M0 = ("-mcpu=cortex-m0plus", "-mthumb")
_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
_M7 = ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard")
_NEWLIB = ("--specs=nano.specs",)
_ARM_LINK = ("--specs=nosys.specs",)
_RV = ("-march=rv32imc", "-mabi=ilp32")
_ESP32C3_MAP = tuple(  # picolibc.ld's memory: the ESP32-C3's 4 MB mapped flash, 384 KB SRAM
    f"-Wl,--defsym={k}={v}"
    for k, v in (
        ("__flash", "0x42000000"),
        ("__flash_size", "0x400000"),
        ("__ram", "0x3FC80000"),
        ("__ram_size", "0x60000"),
    )
)
TARGETS = [
    Target("ATmega328P (Uno)", "avr-gcc", ("-mmcu=atmega328p",), (), (), "double"),
    Target("ATmega2560 (Mega 2560)", "avr-gcc", ("-mmcu=atmega2560",), (), (), "double"),
    Target("Cortex-M0+ (RP2040)", "arm-none-eabi-gcc", _M0, _NEWLIB, _ARM_LINK, "float"),
    Target("Cortex-M0+ (RP2040)", "arm-none-eabi-gcc", _M0, _NEWLIB, _ARM_LINK, "double"),
    Target("Cortex-M4F (Teensy 3.x)", "arm-none-eabi-gcc", _M4F, _NEWLIB, _ARM_LINK, "float"),
    Target("Cortex-M7 (Teensy 4)", "arm-none-eabi-gcc", _M7, _NEWLIB, _ARM_LINK, "double"),
    Target(
        "RV32IMC (ESP32-C3)",
        "riscv64-unknown-elf-gcc",
        _RV,
        ("--specs=picolibc.specs",),
        _ESP32C3_MAP,
        "float",
    ),
]


def _bundles(folder: Path) -> dict[str, Path]:
    from tests.problems import finger_shape

    raw = ROOT / "data" / "external" / "learning-cube-finger"
    alpha = np.loadtxt(raw / "alpha.csv", delimiter=",")
    shapes = np.loadtxt(raw / "shapes.csv", delimiter=",")
    finger = FitData(alpha, shapes, shapes[0], alpha.min(0), alpha.max(0), np.arange(3))
    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 1000.0, (12000, 2))
    s = finger_shape(a, 2)
    smooth = FitData(a, s, s[0], np.zeros(2), np.full(2, 1000.0), np.arange(3))
    out = {}
    for name, data, regions in (
        ("finger46", finger, 46),
        ("finger148", finger, 148),
        ("smooth400", smooth, 400),
    ):
        model = fit_model(data, FitConfig(order=1, partition="tree", regions=regions))
        model.save(folder / f"{name}.model.npz")
        export_bundle(folder / f"{name}.model.npz", folder / f"{name}.npz")
        out[name] = folder / f"{name}.npz"
    return out


def _run(argv: list[str], cwd: Path) -> str:
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or ["no message"]
        said = [ln for ln in lines if "overflowed" in ln or "will not fit" in ln]
        first = next(iter(said + [ln for ln in lines if "error" in ln]), lines[-1])
        raise RuntimeError(first.split(": ", 1)[-1] if "ld" in first else first)
    return proc.stdout


def _sizes(size_tool: str, path: Path, cwd: Path) -> tuple[int, int]:
    """(flash, static RAM) [bytes] of an object or ELF from ``size -A``."""
    flash = ram = 0
    for line in _run([size_tool, "-A", str(path)], cwd).splitlines():
        parts = line.split()
        if len(parts) < 2 or not parts[1].isdigit():
            continue
        name, n = parts[0], int(parts[1])
        if name.startswith((".text", ".rodata", ".progmem", ".init", ".fini", ".vectors")):
            flash += n
        elif name.startswith((".data", ".sdata", ".tdata")):
            flash += n
            ram += n
        elif name.startswith((".bss", ".sbss", ".tbss")):
            ram += n
    return flash, ram


def _stack(prefix: str, folder: Path) -> int:
    """Deepest stack [bytes] of softik_ik_solve: frames of -fstack-usage, calls from relocations."""
    frames = {}
    for line in (folder / "softik_ik.su").read_text().splitlines():
        where, size, _kind = line.rsplit("\t", 2)
        frames[where.rsplit(":", 1)[-1]] = int(size)
    calls: dict[str, set[str]] = {}
    current = None
    dump = _run([f"{prefix}objdump", "-dr", "softik_ik.o"], folder)
    for line in dump.splitlines():
        m = re.match(r"^[0-9a-f]+ <([^>]+)>:", line)
        if m and not m.group(1).startswith(".L"):  # local labels stay in their function
            current = m.group(1)
            calls.setdefault(current, set())
            continue
        m = re.search(r"R_\w+\s+(?:\.text\.)?([A-Za-z_][\w.]*)", line)
        if m and current and m.group(1) in frames and m.group(1) != current:
            calls[current].add(m.group(1))

    def depth(f: str, seen: frozenset[str]) -> int:
        below = [depth(g, seen | {f}) for g in calls.get(f, ()) if g not in seen]
        return frames.get(f, 0) + max(below, default=0)

    return depth("softik_ik_solve", frozenset())


def measure(target: Target, bundle: Path, folder: Path) -> dict[str, int]:
    """Compile the bundle's solver for one target; sizes in bytes."""
    folder.mkdir(parents=True, exist_ok=True)
    src = c_solver_source(bundle)
    (folder / HEADER).write_text(src.header)
    (folder / SOURCE).write_text(src.source)
    (folder / "main.c").write_text(MAIN)
    real = [] if target.real == "double" else ["-DSOFTIK_REAL=float"]
    common = [target.cc, "-std=c99", "-Os", "-ffunction-sections", "-fdata-sections"]
    common += [*target.flags, *target.libc, *real]
    _run([*common, "-fstack-usage", "-c", SOURCE, "-o", "softik_ik.o"], folder)
    link = [*target.link, "-Wl,--gc-sections", "-lm"]
    _run([*common, "main.c", "softik_ik.o", *link, "-o", "ik.elf"], folder)
    size_tool = f"{target.prefix}size"
    solver_flash, _ = _sizes(size_tool, folder / "softik_ik.o", folder)
    flash, ram = _sizes(size_tool, folder / "ik.elf", folder)
    return {
        "solver_flash": solver_flash,
        "flash": flash,
        "ram": ram,
        "stack": _stack(target.prefix, folder),
        "tables_end": _tables_end(target.prefix, folder / "ik.elf", folder),
    }


def _tables_end(prefix: str, elf: Path, cwd: Path) -> int:
    """One past the highest flash address [bytes] of the solver's tables (softik_* objects)."""
    end = 0
    for line in _run([f"{prefix}objdump", "-t", str(elf)], cwd).splitlines():
        parts = line.split()
        if len(parts) >= 6 and " O " in line and parts[-1].startswith("softik_"):
            end = max(end, int(parts[0], 16) + int(parts[-2], 16))
    return end


def main() -> int:
    out = (Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "build" / "boards").resolve()
    missing = sorted({t.cc for t in TARGETS if shutil.which(t.cc) is None})
    if missing:
        print(
            f"missing cross compilers {missing}: run make board-toolchains (as root)",
            file=sys.stderr,
        )
        return 1
    out.mkdir(parents=True, exist_ok=True)
    bundles = _bundles(out)
    print(
        "| target | real | bundle | solver flash | program flash | static RAM | solver stack "
        "| tables end |"
    )
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for target in TARGETS:
        for name, path in bundles.items():
            tag = re.sub(r"\W+", "_", f"{target.board}_{target.real}_{name}").strip("_")
            try:
                s = measure(target, path, out / tag)
            except RuntimeError as e:
                print(f"| {target.board} | {target.real} | {name} | does not build: {e} | | | | |")
                continue
            end = f"{s['tables_end']:,}" if target.cc == "avr-gcc" else "–"
            print(
                f"| {target.board} | {target.real} | {name} | {s['solver_flash']:,} | "
                f"{s['flash']:,} | {s['ram']:,} | {s['stack']:,} | {end} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

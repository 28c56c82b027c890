"""The generator's options as written on the command line: the error schedule, the image size, the city.

Parsed here, once, for ``mapval synth`` and for :func:`~.generate.synthesize`
(which takes the schedule as text or as parsed entries).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError

#: Injected error patches by default: length along the road and width across it (m).
ERROR_PATCH_M = (8.0, 3.0)
#: The error schedule frames cycle through unless one is given (``--errors``).
DEFAULT_ERRORS = "fp,fn,none"
_ERROR_ITEM = re.compile(r"(fp|fn|none)(?::(\d+(?:\.\d*)?)[xX×](\d+(?:\.\d*)?))?(?:\*(\d+))?")
#: A city folder name: Cityscapes' are lower-case words; '_' separates the parts of a frame name.
CITY_NAME = re.compile(r"^[a-z][a-z0-9-]*$")


@dataclass(frozen=True)
class ErrorSpec:
    """One entry of an error schedule: the kind and the patch size (length along the road, width across, m)."""

    kind: str
    length_m: float = ERROR_PATCH_M[0]
    width_m: float = ERROR_PATCH_M[1]

    def __str__(self) -> str:
        return self.kind if self.kind == "none" else f"{self.kind}:{self.length_m:g}x{self.width_m:g}"


def parse_errors(text: str) -> list[ErrorSpec]:
    """An error schedule: a comma list of ``fp``, ``fn`` or ``none``, each optionally with a patch size
    ``:LENGTHxWIDTH`` in metres and a repeat count ``*N``; frames take the entries in turn, cyclically.

    ``"none*3,fp:16x5*5"`` is three clean frames then five with a 16 × 5 m false-positive patch.
    Without a size a patch is 8 × 3 m.
    """
    schedule: list[ErrorSpec] = []
    for item in text.split(","):
        match = _ERROR_ITEM.fullmatch(item.strip())
        if not match:
            raise ConfigError(
                f"error schedule entry {item.strip()!r}: expected fp, fn or none, optionally "
                "with :LENGTHxWIDTH metres and *COUNT, e.g. fp:12x4*3"
            )
        kind, length, width, count = match.groups()
        if kind == "none" and length is not None:
            raise ConfigError(f"error schedule entry {item.strip()!r}: 'none' takes no patch size")
        size = ERROR_PATCH_M if length is None else (float(length), float(width))
        if not (1.0 <= size[0] <= 30.0 and 0.5 <= size[1] <= 15.0):
            raise ConfigError(f"error schedule entry {item.strip()!r}: a patch must be 1–30 m long and 0.5–15 m wide")
        repeat = 1 if count is None else int(count)
        if repeat < 1:
            raise ConfigError(f"error schedule entry {item.strip()!r}: the count must be at least 1")
        schedule += [ErrorSpec(kind, *size)] * repeat
    return schedule


def parse_size(text: str) -> tuple[int, int]:
    """``"2048x1024"`` → (2048, 1024); the aspect ratio must be Cityscapes' 2:1 (the calibration is scaled)."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if not match:
        raise ConfigError(f"image size must be WIDTHxHEIGHT, e.g. 1024x512, not {text!r}")
    width, height = int(match[1]), int(match[2])
    if width < 64 or height < 32 or width != 2 * height:
        raise ConfigError(
            f"image size {width}x{height}: must be 2:1 (the Cityscapes calibration is 2048x1024) and at least 64x32"
        )
    return width, height


def default_city(map_path: Path | None) -> str:
    """The city folder name: ``darmstadt`` for the generated town, else the map file name's first word."""
    if map_path is None:
        return "darmstadt"
    match = re.match(r"[a-z]+", map_path.name.lower())
    return match[0] if match else "synth"

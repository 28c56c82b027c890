"""The Cityscapes dataset layout: frames and their files, and prediction folders.

Real Cityscapes and the generated scenes (``mapval synth``) share this one reader,
so its conventions are Cityscapes' exactly::

    ROOT/leftImg8bit/<split>/<city>/<city>_<seq>_<frame>_leftImg8bit.png
    ROOT/gtFine/<split>/<city>/<city>_<seq>_<frame>_gtFine_labelIds.png
    ROOT/camera/<split>/<city>/<city>_<seq>_<frame>_camera.json
    ROOT/vehicle/<split>/<city>/<city>_<seq>_<frame>_vehicle.json

A frame is known when any of these files exists; the paths of the missing ones
are ``None``, so a caller decides what it needs (a ground-truth run needs the
labels, a prediction run only camera and vehicle). Predictions follow the
Cityscapes results convention: one folder, possibly nested, of
``<city>_<seq>_<frame>*.png``. Only directory listings are read here; the files'
contents are read, each field checked, by :mod:`.vehicle` and :mod:`.images`, and
:mod:`.checks` checks a frame's files against each other.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import DatasetError

#: ``<city>_<seq>_<frame>``: seq and frame are six digits in Cityscapes; a city name has no underscore.
_NAME = re.compile(r"(?P<city>[^_/\\]+)_(?P<seq>\d{6})_(?P<frame>\d{6})")
#: The fine-annotated splits, the ones ``"all"`` stands for (train_extra has coarse labels only).
FINE_SPLITS = ("train", "val", "test")
ALL = "all"

#: Folder and file suffix of each per-frame file, as Cityscapes names them.
_LAYOUT = {
    "image": ("leftImg8bit", "_leftImg8bit.png"),
    "label_ids": ("gtFine", "_gtFine_labelIds.png"),
    "camera": ("camera", "_camera.json"),
    "vehicle": ("vehicle", "_vehicle.json"),
}


@dataclass(frozen=True)
class FrameRef:
    """One frame of a split: its name parts and the paths of its files (``None`` where absent)."""

    split: str
    city: str
    seq: str
    frame: str
    image: Path | None = None
    label_ids: Path | None = None
    camera: Path | None = None
    vehicle: Path | None = None

    @property
    def name(self) -> str:
        """``<city>_<seq>_<frame>``, the key every Cityscapes file and prediction of this frame starts with."""
        return f"{self.city}_{self.seq}_{self.frame}"


def parse_name(filename: str) -> tuple[str, str, str] | None:
    """``(city, seq, frame)`` from a Cityscapes file name, or ``None`` when it does not start with one."""
    match = _NAME.match(filename)
    return (match["city"], match["seq"], match["frame"]) if match else None


class CityscapesDataset:
    """A Cityscapes-layout tree at ``root``; reads directory listings only, never file contents."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"dataset root {self.root} is not a directory")
        if not any((self.root / folder).is_dir() for folder, _ in _LAYOUT.values()):
            raise DatasetError(
                f"{self.root} has none of the Cityscapes folders {', '.join(folder for folder, _ in _LAYOUT.values())}"
            )

    def __repr__(self) -> str:
        return f"CityscapesDataset({str(self.root)!r})"

    def splits(self) -> list[str]:
        """The split folders present under any of the layout folders, sorted."""
        found: set[str] = set()
        for folder, _ in _LAYOUT.values():
            base = self.root / folder
            if base.is_dir():
                found.update(p.name for p in base.iterdir() if p.is_dir())
        return sorted(found)

    def _resolve_splits(self, split: str) -> list[str]:
        present = self.splits()
        if split == ALL:
            return [s for s in FINE_SPLITS if s in present]
        if split not in present:
            raise DatasetError(f"split {split!r} not in {self.root} (present: {', '.join(present) or 'none'})")
        return [split]

    def cities(self, split: str) -> list[str]:
        """The city folders of ``split`` (``"all"``: of train, val and test), sorted."""
        found: set[str] = set()
        for name in self._resolve_splits(split):
            for folder, _ in _LAYOUT.values():
                base = self.root / folder / name
                if base.is_dir():
                    found.update(p.name for p in base.iterdir() if p.is_dir())
        return sorted(found)

    def frames(self, split: str, cities: Sequence[str] | None = None) -> list[FrameRef]:
        """Every frame of ``split`` (optionally only ``cities``), sorted by name then split.

        ``split="all"`` means train, val and test together (the finely annotated
        Cityscapes splits; the paper's study used train and val). A requested city
        that is in none of the splits is an error, so a typo does not give an empty run.
        """
        names = self._resolve_splits(split)
        wanted = None if cities is None else list(cities)
        if wanted is not None:
            known = set(self.cities(split))
            missing = [c for c in wanted if c not in known]
            if missing:
                raise DatasetError(
                    f"city {', '.join(missing)} not in split {split!r} of {self.root} "
                    f"(present: {', '.join(sorted(known)) or 'none'})"
                )
        refs: list[FrameRef] = []
        for split_name in names:
            found: dict[tuple[str, str, str], dict[str, Path]] = {}
            for key, (folder, suffix) in _LAYOUT.items():
                base = self.root / folder / split_name
                if not base.is_dir():
                    continue
                for city_dir in sorted(p for p in base.iterdir() if p.is_dir()):
                    if wanted is not None and city_dir.name not in wanted:
                        continue
                    for path in city_dir.glob(f"*{suffix}"):
                        parts = parse_name(path.name)
                        if parts is None or path.name != f"{parts[0]}_{parts[1]}_{parts[2]}{suffix}":
                            continue
                        if parts[0] != city_dir.name:
                            raise DatasetError(f"{path} is named for city {parts[0]!r} but lies in {city_dir.name!r}")
                        found.setdefault(parts, {})[key] = path
            refs.extend(
                FrameRef(
                    split_name,
                    *parts,
                    image=paths.get("image"),
                    label_ids=paths.get("label_ids"),
                    camera=paths.get("camera"),
                    vehicle=paths.get("vehicle"),
                )
                for parts, paths in found.items()
            )
        refs.sort(key=lambda r: (r.name, r.split))
        return refs


def find_predictions(directory: str | Path) -> dict[str, Path]:
    """Predictions in the Cityscapes results convention: ``name → path`` for every ``<city>_<seq>_<frame>*.png``.

    The folder is searched recursively (result folders are often split by city).
    Two files for one frame are an error: which one to score would be a guess.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise DatasetError(f"predictions folder {directory} is not a directory")
    found: dict[str, Path] = {}
    for path in sorted(directory.rglob("*.png")):
        parts = parse_name(path.name)
        if parts is None or not path.is_file():
            continue
        name = "_".join(parts)
        if name in found:
            raise DatasetError(f"two predictions for frame {name}: {found[name]} and {path}")
        found[name] = path
    return found

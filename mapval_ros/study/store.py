"""Per-frame records written as they finish (``REPORT_DIR/frames.jsonl``), so a stopped study resumes.

One JSON object a line: first a header with the study's options
(:meth:`StudyConfig.key`), then one record per frame, each flushed when written.
A run killed outright may leave a last line cut short; it is ignored (that
frame is computed again). A resumed run must have the options of the header,
or it would mix frames of two different studies.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO

from ..errors import ConfigError
from .record import FrameRecord

FILE = "frames.jsonl"
#: Format 3 records say whether each studied frame is judged (``not_judged``); format 2 records lack that, and
#: format 1 records also each studied frame's errors by road. Each earlier format with what its records lack.
_FORMAT = "mapval study frames 3"
_EARLIER = {
    "mapval study frames 1": "the roads of each frame's errors",
    "mapval study frames 2": "whether each frame is judged (a road of the map near it)",
}


class ResultStore:
    """The records of one study's REPORT_DIR: those found when resuming, and the ones appended since."""

    def __init__(self, folder: Path, key: dict, resume: bool) -> None:
        self.path = folder / FILE
        self.key = key
        self.records: dict[str, FrameRecord] = {}
        self.resumed = 0
        self._file: IO[str] | None = None
        self.refuse_taken(folder, resume)
        if resume and self.path.exists():
            self._load()
        else:
            self._file = self.path.open("w", encoding="utf-8")
            self._write({"format": _FORMAT, "options": key})
        self.resumed = len(self.records)

    @staticmethod
    def refuse_taken(folder: Path, resume: bool) -> None:
        """ConfigError when ``folder`` already holds a study and this is no resume (before anything is written)."""
        if (folder / FILE).exists() and not resume:
            raise ConfigError(
                f"{folder} already holds the frames of a study ({FILE}): pass {{resume}} to "
                "continue it, or give another {out}",
                parameters=("resume", "out"),
            )

    @staticmethod
    def discard_other(folder: Path, key: dict) -> bool:
        """Remove ``folder``'s frames when they are of other options than ``key`` (a fold's map the repair wrote
        again from other frames): whether it did. For a store the study derives, whose records it can compute again."""
        path = folder / FILE
        if not path.exists():
            return False
        with path.open(encoding="utf-8") as f:
            header = _header(f.readline())
        if header is not None and header.get("format") == _FORMAT and header.get("options") == key:
            return False
        path.unlink()
        return True

    def _load(self) -> None:
        lines = self.path.read_text(encoding="utf-8").split("\n")
        header = _header(lines[0])
        if header is not None and header.get("format") in _EARLIER:
            raise ConfigError(
                f"{self.path}: written by an earlier mapval, without {_EARLIER[header['format']]}; "
                "resuming would leave it out of the report: run the study again with another {out}",
                parameters=("out",),
            )
        if header is None or header.get("format") != _FORMAT:
            raise ConfigError(
                f"{self.path}: not the frames file of a mapval study; remove it or give another {{out}}",
                parameters=("out",),
            )
        if header.get("options") != self.key:
            differ = sorted(
                k for k in set(self.key) | set(header.get("options", {})) if header["options"].get(k) != self.key.get(k)
            )
            raise ConfigError(
                f"{self.path}: that study had other options ({', '.join(differ)}); "
                "resume with the same ones, or give another {out}",
                parameters=("out",),
            )
        good = 1
        for line in lines[1:]:
            try:
                record = json.loads(line)
            except ValueError:
                break  # a last line cut short by a kill
            self.records[record["frame"]] = FrameRecord.from_json(record)
            good += 1
        kept = "\n".join(lines[:good]) + "\n"
        with self.path.open("r+", encoding="utf-8") as f:  # drop a cut line, so appends start on a line of their own
            f.truncate(len(kept.encode("utf-8")))
        self._file = self.path.open("a", encoding="utf-8")

    def _write(self, obj: dict) -> None:
        assert self._file is not None
        self._file.write(json.dumps(obj, allow_nan=False) + "\n")
        self._file.flush()

    def add(self, record: FrameRecord) -> None:
        self.records[record.frame] = record
        self._write(record.to_json())

    def close(self) -> None:
        if self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None


def _header(line: str) -> dict | None:
    """A frames file's first line as its header object, or None when it is none."""
    try:
        header = json.loads(line)
    except ValueError:
        return None
    return header if isinstance(header, dict) else None

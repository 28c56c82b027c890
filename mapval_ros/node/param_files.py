"""File parameters of a parameters file are relative to that file, as a user who writes ``roi.png`` beside it means.

ROS hands a parameter's string to the node as it is, and a relative path would be
read from the node's working directory: a study's ``thresholds.yaml`` naming its
``roi.png`` would work only when the node starts in the study's folder. Before
ROS reads the command line, each ``--params-file`` that sets
:data:`FILE_PARAMETERS` to a relative path gets a ``-p NAME:=ABSOLUTE`` right
after it, so later files and ``-p`` still override it as ROS orders them.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from ..runtime.settings import NODE_NAME

FILE_PARAMETERS = ("roi.mask_file",)


def _relative_files(path: Path) -> dict[str, str]:
    """The file parameters ``path`` sets to a relative path (for this node or ``/**``); {} for a file ROS will
    refuse itself."""
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return {}
    found: dict[str, str] = {}
    for key in (NODE_NAME, f"/{NODE_NAME}", "/**"):
        params = doc.get(key, {}).get("ros__parameters") if isinstance(doc, dict) else None
        if not isinstance(params, dict):
            continue
        for name in FILE_PARAMETERS:
            value = _lookup(params, name)
            if isinstance(value, str) and value and not Path(value).is_absolute():
                found[name] = str((path.parent / value).resolve())
    return found


def _lookup(params: dict, name: str) -> object:
    """``roi.mask_file`` nested (``roi: {mask_file: ...}``) or flat (``roi.mask_file: ...``)."""
    if name in params:
        return params[name]
    head, _, rest = name.partition(".")
    inner = params.get(head)
    return _lookup(inner, rest) if rest and isinstance(inner, dict) else None


def resolve_param_files(argv: list[str]) -> list[str]:
    """``argv`` with each relative file parameter of a ``--params-file`` made absolute against that file."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        out.append(argv[i])
        if argv[i] == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
            for name, value in _relative_files(Path(argv[i + 1])).items():
                out += ["-p", f"{name}:={value}"]
            i += 1
        i += 1
    return out

"""What ships inside the package, and the one reader of rfdan's text files.

Not a paper concept: the house's plumbing. The shipped folders (``specs/``, ``configs/``,
``zoo/``) and :func:`parse_yaml`, which every YAML file rfdan reads goes through (specs,
pools, episode sets, training configs). A file that is not UTF-8, is not valid YAML,
writes a key twice in one mapping or uses an alias (``*name``) is one
:class:`~rfdan.errors.RfdanError` line naming the file, and where it can the line and the
key, never a traceback and never a silent choice between the two values.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from rfdan.errors import RfdanError, SpecError

PACKAGE_DIR = Path(__file__).parent
SPEC_DIR = PACKAGE_DIR / "specs"      # Table 1's specs and the worlds of Table 3
CONFIG_DIR = PACKAGE_DIR / "configs"  # training presets, one per agent and setting
ZOO_DIR = PACKAGE_DIR / "zoo"         # trained agents (rfdan/dan/zoo.py indexes them)


def shipped_names(folder: Path, suffix: str = ".yaml") -> list[str]:
    """The names (file stems) of the files of one shipped folder."""
    return sorted(p.stem for p in folder.glob(f"*{suffix}"))


def read_text(path: Path, error: type[RfdanError] = SpecError) -> str:
    """A spec, pool, set or config file's text; unreadable or non-UTF-8 files are one-line errors."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file (byte {exc.start}: "
                    f"{exc.object[exc.start:exc.start + 1]!r})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None


class _DuplicateKey(yaml.MarkedYAMLError):
    pass


class _Alias(yaml.MarkedYAMLError):
    pass


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key written twice in one mapping (PyYAML keeps the
    last one silently, so a typo'd copy of a key would override the first) and any alias
    (``*name``): no rfdan file needs one, and a few nested aliases (a "billion laughs")
    expand into gigabytes when walked or echoed in a message."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _Alias(problem=f"an alias (*{event.anchor}): rfdan files do not use "
                                 "anchors and aliases; write the value out",
                         problem_mark=event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: PyYAML's own check reports it
                break
            if duplicate:
                raise _DuplicateKey(problem=f"key {key!r} is written twice",
                                    problem_mark=key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _StrictLoader.construct_mapping)
# Numbers as people write them: YAML 1.1 (PyYAML's) reads 1e-4 and 1.0e300 as strings (its
# floats need a dot and a signed exponent); YAML 1.2 and every other reader take them as
# floats, and so does rfdan. Checked after PyYAML's own int and float patterns.
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)$"),
    list("-+0123456789."))


def parse_yaml(path: Path, error: type[RfdanError] = SpecError) -> Any:
    """A YAML file's data; a syntax error or a duplicated key names the line and column."""
    try:
        return yaml.load(read_text(path, error), Loader=_StrictLoader)  # noqa: S506 (safe loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        kind = ("duplicated key" if isinstance(exc, _DuplicateKey) else
                "alias" if isinstance(exc, _Alias) else "YAML syntax error")
        raise error(f"{path}: {kind}{where}: {problem}") from None


def parse_yaml_value(text: str) -> Any:
    """One value written on the command line (``--set lr=1e-4``) as a file's would be read:
    the same loader, so ``1e-4`` is a float here too. Raises ``yaml.YAMLError``."""
    return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (safe loader)

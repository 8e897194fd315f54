"""Space files: found by name or path, read as strict YAML, ``extends:`` resolved.

The YAML is read strictly (``SpaceLoader``: no aliases, no repeated keys, no
integer too long to read, no file over 1 MiB); what it says is checked next,
by ``sweeper.space.schema``. Every problem is one ``SpaceError`` naming the
file, the key (or line) and what was expected.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import yaml

from agents.validation import clip, show, show_typed
from sweeper.space.schema import ComparisonDocument, SearchDocument

SPACES_DIR = Path(__file__).resolve().parents[2] / "search_spaces"
# A space is a page of YAML (the shipped ones are under 3 KiB); a bigger file is
# not one, and is refused before it is read into memory.
MAX_SPACE_BYTES = 1 << 20
MAX_DEPTH = 32  # levels of nested mappings and lists (the shipped spaces use 4)
# Every key a space may have at its top, of either kind (``extends`` is resolved first).
TOP_KEYS = {*SearchDocument.model_fields, *ComparisonDocument.model_fields}


class SpaceError(ValueError):
    """A malformed search space: one line naming the file, the key and what was expected."""

    def __init__(self, source: str, key: str, message: str) -> None:
        super().__init__(f"{clip(source, 200)}: {clip(key)}: {message}")


def resolve_space_path(name_or_path: str) -> Path:
    """A space given by name (``random_dqn``) or by path (``my/space.yaml``)."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or "/" in name_or_path:
        if not _is_file(candidate):
            raise SpaceError(name_or_path, "file", "no such search space file")
        return candidate
    for folder in (Path.cwd() / "search_spaces", SPACES_DIR):
        path = folder / f"{name_or_path}.yaml"
        if _is_file(path):
            return path
    known = available_spaces()
    close = difflib.get_close_matches(name_or_path, known, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    raise SpaceError(name_or_path, "space", f"unknown search space; {hint}`sweeper list` "
                     f"lists the {len(known)} known ones, or give a YAML file's path")  # fmt: skip


def _is_file(path: Path) -> bool:
    """Whether ``path`` is a file; a name the OS cannot even look up (too long) is not."""
    try:
        return path.is_file()
    except OSError:
        return False


def available_spaces() -> list[str]:
    names = {p.stem for p in SPACES_DIR.glob("*.yaml")}
    names |= {p.stem for p in (Path.cwd() / "search_spaces").glob("*.yaml")}
    return sorted(names)


class RefusedYAML(yaml.MarkedYAMLError):
    """Valid YAML that a search space may not use; ``problem`` says what, at ``problem_mark``."""

    def __init__(self, mark: yaml.Mark, problem: str) -> None:
        super().__init__(problem=problem, problem_mark=mark)


class SpaceLoader(yaml.SafeLoader):
    """PyYAML's safe loader, made strict where a space must not be ambiguous or huge.

    - No aliases (``*name``). Aliases of aliases expand exponentially (a "billion
      laughs" file of a few hundred bytes is a list of 10^9 items once printed or
      saved); nothing shipped uses them, and ``extends:`` is how spaces share
      settings. Anchors alone are harmless and ignored.
    - No key twice in one mapping: PyYAML keeps the last one without a word.
    - An integer too long for Python to read is an error at its line, not a crash.
    - No nesting deeper than ``MAX_DEPTH``: a few hundred levels of ``[[[`` would
      exhaust Python's recursion limit in the loader or in validation.
    """

    depth = 0  # of the node being composed

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise RefusedYAML(
                event.start_mark,
                f"YAML aliases (*{clip(event.anchor, 30)}) are not allowed in a search space; "
                "write the value out, or share settings with extends:",
            )
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                raise RefusedYAML(self.peek_event().start_mark, f"nested deeper than {MAX_DEPTH} "
                                  "levels; a search space is a few levels deep")  # fmt: skip
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # a merge key (<<) may repeat; what it merges may be overridden
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node.start_mark.line)
            except TypeError:  # an unhashable key: PyYAML's own error says so below
                continue
            if first != key_node.start_mark.line:
                raise RefusedYAML(
                    key_node.start_mark,
                    f"duplicate key {show(key)} (first on line {first + 1}); "
                    "a key may appear once in a mapping",
                )
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:  # more digits than sys.get_int_max_str_digits()
            raise RefusedYAML(node.start_mark, "an integer too long to read") from None


SpaceLoader.add_constructor("tag:yaml.org,2002:int", SpaceLoader.construct_yaml_int)


def load_yaml(text: str) -> Any:
    """``text`` read as YAML by the strict ``SpaceLoader``; raises ``yaml.YAMLError``.
    Every YAML a user gives (space files, ``--set`` values) is read through here."""
    loader = SpaceLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _read_yaml(path: Path) -> Any:
    source = str(path)
    try:
        with path.open("rb") as file:
            raw = file.read(MAX_SPACE_BYTES + 1)
        if len(raw) > MAX_SPACE_BYTES:
            raise SpaceError(source, "file", "expected a search space of at most 1 MiB, got more")
        return load_yaml(raw.decode())
    except RefusedYAML as error:
        raise SpaceError(source, f"line {error.problem_mark.line + 1}", error.problem) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "yaml"
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise SpaceError(source, where, f"not valid YAML ({clip(problem)})") from None
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise SpaceError(source, "file", f"cannot read ({clip(reason)})") from None


def read_document(path: Path) -> Any:
    """The YAML document of the space file at ``path``, with ``extends:`` resolved."""
    return _load_document(path, ())


def _load_document(path: Path, chain: tuple[Path, ...]) -> Any:
    """The YAML document at ``path``, with ``extends: BASE`` resolved.

    A space that extends another takes the base's keys and overrides them:
    mappings merge key by key, anything else (lists included) is replaced.
    The base's ``name`` is never inherited. A base that is not a space is
    named, never shown: ``extends:`` may point at any file."""
    data = _read_yaml(path)
    if not isinstance(data, dict) or "extends" not in data:
        return data
    source = str(path)
    base_name = data.pop("extends")
    if not isinstance(base_name, str) or not base_name:
        raise SpaceError(
            source, "extends", f"expected the name of a space, got {show_typed(base_name)}"
        )
    sibling = path.parent / f"{base_name}.yaml"
    try:
        base_path = sibling if _is_file(sibling) else resolve_space_path(base_name)
    except SpaceError:
        raise SpaceError(source, "extends", f"no space named {show(base_name)}") from None
    if base_path.resolve() in chain or base_path.resolve() == path.resolve():
        raise SpaceError(source, "extends", f"{show(base_name)} extends itself (a cycle)")
    base = _load_document(base_path, (*chain, path.resolve()))
    if not isinstance(base, dict):
        raise SpaceError(
            source,
            "extends",
            f"{base_path} is not a search space (expected a mapping of space keys, "
            f"got {_kind(base)})",
        )
    if not all(isinstance(key, str) and key in TOP_KEYS for key in base):
        # A mapping, but not of space keys (any "key: value" file: /etc/shadow): its
        # keys are its content, so none is named.
        raise SpaceError(
            source, "extends", f"{base_path} is not a search space (it has keys no space has)"
        )
    base.pop("name", None)
    return _merge(base, data)


def _merge(base: dict, override: dict) -> dict:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _kind(value: Any) -> str:
    """What a value is, without any of it: ``nothing``, ``a str``, ``a list``."""
    return "nothing" if value is None else f"a {type(value).__name__}"

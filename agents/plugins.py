"""Agents from outside this package (docs/EXTENDING.md has the contract and an example).

An outside agent is an ``AgentSpec`` object, found in one of two ways:

- named in full as ``package.module:NAME`` (a space's ``agent:``, or
  ``sweeper train``); the module is imported, as any Python code is, so a
  space that names one is as trusted as the module it names;
- registered by an installed package under the entry-point group
  ``lunar_sweeper.agents``, by a short name (``sweeper list`` shows them).

Either way the agent's name in the sweep (in its space, config.json, labels)
is the name it was found by, so every worker process, report and replay
finds the same object again. A spec written for another contract version
is refused before anything runs.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import re
from importlib.metadata import EntryPoint, entry_points
from types import ModuleType

from agents.base import AGENT_CONTRACT, AgentSpec
from agents.validation import clip

ENTRY_POINT_GROUP = "lunar_sweeper.agents"
# package.module:NAME with Python identifiers only: never a file path.
_MODULE = r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*"
_REFERENCE = re.compile(_MODULE + r":[A-Za-z_]\w*")


class PluginError(ValueError):
    """An outside agent or module that cannot be used; its message is one line."""


def is_reference(name: str) -> bool:
    """Whether ``name`` has the ``package.module:NAME`` form."""
    return ":" in name


@functools.cache
def registered() -> dict[str, EntryPoint]:
    """The agents installed packages register, by name (read once per process)."""
    return {point.name: point for point in entry_points(group=ENTRY_POINT_GROUP)}


@functools.cache
def outside_agent(name: str) -> AgentSpec:
    """The outside agent ``name`` (a reference or a registered name), checked."""
    if is_reference(name):
        if not _REFERENCE.fullmatch(name):
            raise PluginError(f"expected package.module:NAME (Python identifiers), "
                              f"got {clip(repr(name))}")  # fmt: skip
        module_name, attribute = name.split(":")
        where = name
        module = import_module(module_name, name)
        found = getattr(module, attribute, None)
        if found is None:
            raise PluginError(f"{clip(name)}: module {module_name} has no {attribute}")
    else:
        point = registered().get(name)
        if point is None:
            raise PluginError(f"unknown agent {clip(repr(name))}")
        where = f"{name} (entry point {point.value} of {ENTRY_POINT_GROUP})"
        try:
            found = point.load()
        except Exception as error:  # the plugin's own import failed
            failure = f"{type(error).__name__}: {clip(str(error))}"
            raise PluginError(f"{clip(where)}: cannot load it: {failure}") from None
    return dataclasses.replace(_checked(found, where), name=name)


def import_module(module_name: str, name: str) -> ModuleType:
    """``module_name`` imported, for ``name`` (what the user wrote); PluginError,
    one line naming it, when it is not installed or its own code fails."""
    if not re.fullmatch(_MODULE, module_name):
        raise PluginError(f"expected a module name (dotted Python identifiers), "
                          f"got {clip(repr(module_name))}")  # fmt: skip
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        missing = error.name or ""
        if module_name == missing or module_name.startswith(missing + "."):  # not a dependency
            raise PluginError(f"{clip(name)}: no module named {missing} "
                              "(is its package installed?)") from None  # fmt: skip
        raise PluginError(f"{clip(name)}: importing {module_name} failed: "
                          f"{clip(str(error))}") from None  # fmt: skip
    except Exception as error:  # the module's own import-time code failed
        raise PluginError(f"{clip(name)}: importing {module_name} failed: "
                          f"{type(error).__name__}: {clip(str(error))}") from None  # fmt: skip


def _checked(found: object, where: str) -> AgentSpec:
    if not isinstance(found, AgentSpec):
        raise PluginError(f"{clip(where)} is a {type(found).__name__}, "
                          "expected an agents.AgentSpec")  # fmt: skip
    if found.contract != AGENT_CONTRACT:
        raise PluginError(f"{clip(where)} was written for agent contract {found.contract}; "
                          f"this sweeper has contract {AGENT_CONTRACT} "
                          "(docs/EXTENDING.md lists the changes)")  # fmt: skip
    return found

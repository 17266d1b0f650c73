"""YAML reading for the rig's machine files, overrides, sidecars and descriptions.

PyYAML implements YAML 1.1, where a float needs a dot: ``1e-4`` and ``2E+3`` load as
strings, so a machine file or a CSV sidecar written by hand (or ``json.dumps`` of a small
number, ``2e-06``) would be refused as "not a number". :func:`safe_load` is
``yaml.safe_load`` with YAML 1.2's float syntax (exponent without a dot) added.
"""

from __future__ import annotations

import re

import yaml


class _Loader(yaml.SafeLoader):
    """SafeLoader that also resolves ``1e-4``-style floats."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def safe_load(text):
    """``yaml.safe_load`` that reads ``1e-4`` as a float (raises ``yaml.YAMLError`` as it does)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass

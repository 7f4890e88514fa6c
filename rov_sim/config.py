"""Where the package's shipped configuration lives, and strict YAML loading with readable errors."""
from __future__ import annotations

import os
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A configuration file is missing a key or holds a value we refuse; the message names the key."""


def config_dir() -> Path:
    """`config/` of the source tree, else `share/rov_dp/config` of an installed prefix."""
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():
        return here
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "share" / "rov_dp" / "config"
        if prefix and candidate.is_dir():
            return candidate
    raise ConfigError("cannot find rov_dp's config/ directory (source tree or AMENT_PREFIX_PATH share/rov_dp)")


def config_path(name: str) -> Path:
    """A shipped config file by bare name (`bluerov2_heavy.yaml`) or any path given by the user."""
    p = Path(name)
    if p.is_file():
        return p
    return config_dir() / name


# libyaml's loader when PyYAML has it (the wheels do): ~10x faster, and a node loads five or more config files at
# start-up; the pure-Python SafeLoader parses the same subset otherwise.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def load_yaml(path: str | Path) -> dict:
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.load(f, Loader=_LOADER)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


def get(tree: dict, dotted: str, source: str = "config"):
    """tree['a']['b'] for 'a.b', unwrapping {value:, source:} leaves; a missing key names itself."""
    node = tree
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"{source}: missing key '{dotted}'")
        node = node[part]
    if isinstance(node, dict) and "value" in node:
        node = node["value"]
    return node

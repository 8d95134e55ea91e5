"""YAML as imuarm's files write and read it: exact floats, flow lists, and one message for a text that is not YAML.

Used by the calibration and noise files, the simulated device model, the link faults and the teleop settings, so that
all of them write a number the same way (and read back the same bits), and read within the same limits: a text of at
most MAX_TEXT_CHARS characters with at most MAX_ALIASES aliases, checked before anything is built from it (an alias
tree, "billion laughs", is a few lines of text that build into gigabytes).
"""

from __future__ import annotations

import math
import numbers
import re

import yaml

from imuarm.quote import quote

# imuarm's YAML files are a few kB (a calibration file about 8 kB); 1 MiB leaves room for a long fault list.
MAX_TEXT_CHARS = 2**20
# imuarm writes no anchors or aliases, and none of its files needs one; a hand-written file may use a few. With k
# aliases a document builds at most ~3^(k/3) times its text (k = 8: 18×).
MAX_ALIASES = 8


def float_text(x) -> str:
    """The shortest text that reads back to the same float (repr), with a '.' in the mantissa.

    YAML 1.1 readers (PyYAML's safe_load) take "1e-05" for a string; "1.0e-05" is a float to every reader.
    """
    text = repr(float(x))
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def value_text(v, quote_strings: bool = True) -> str:
    """One value as YAML flow text: null (None, NaN), true/false, integers, exact floats, [lists], strings.

    quote_strings: always in double quotes (the calibration files), or plain where YAML reads a plain word back as
    the same string, quoted only where it would not (the device model and the teleop settings).
    """
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value_text(x, quote_strings) for x in v) + "]"
    if isinstance(v, str):
        text = yaml.safe_dump(v, default_style='"' if quote_strings else None, width=10**6)
        return text.strip().removesuffix("...").strip()
    if isinstance(v, numbers.Integral):
        return str(int(v))
    return float_text(v)


def parse(text: str, source, error: type[Exception] = ValueError, loader=yaml.SafeLoader):
    """The data of a YAML text; a text that is not YAML, or past the limits above, raises `error` naming `source`."""
    if len(text) > MAX_TEXT_CHARS:
        raise error(
            f"{source}: {len(text)} characters, more than the {MAX_TEXT_CHARS} an imuarm YAML file may have "
            "(an imuarm file is a few kB): not read"
        )
    try:
        alias = _alias_past_limit(text, loader)
        data = None if alias is not None else yaml.load(text, Loader=loader)
    except (yaml.YAMLError, ValueError) as exc:  # ValueError: a number the constructor cannot take (4300+ digits)
        raise error(f"{source}: not valid YAML: {exc}") from None
    if alias is not None:
        raise error(
            f"{source}: more than {MAX_ALIASES} YAML aliases (*{alias.anchor[:40]} at line "
            f"{alias.start_mark.line + 1}); imuarm's files need none: write the values out"
        )
    return data


def _alias_past_limit(text: str, loader):
    """The first alias past MAX_ALIASES, from the parser's events (nothing is built yet), or None."""
    aliases = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                return event
    return None


def parse_as(text: str, source, build, error: type[Exception] = ValueError, loader=yaml.SafeLoader):
    """build(data) of a YAML text; a text that is not YAML, and any `error` build raises, name `source` first."""
    data = parse(text, source, error, loader)
    try:
        return build(data)
    except error as exc:
        raise error(f"{source}: {exc}") from None


class Yaml12FloatLoader(yaml.SafeLoader):
    """Safe loader that also reads YAML 1.2 floats such as 1e-5 (PyYAML's 1.1 rules would make them strings)."""


Yaml12FloatLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)

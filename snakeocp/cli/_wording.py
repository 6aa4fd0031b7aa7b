"""Refusals in the words of the command line: a message of the API that names a
parameter by its Python name (``n_links must be in [2, 100]``) names the option the
user typed instead (``--links must be in [2, 100]``).

The API keeps its own words for its callers; only the command line's message is
reworded, and only for an option that was given (on the command line or in the
``--config`` file), so that a value from elsewhere (a coefficient file, the data)
is never blamed on an option.
"""

from __future__ import annotations

import re

__all__ = ["in_option_words"]

#: API names that differ from the option's destination
ALIASES = {"n_links": "links"}

#: the names a message opens with (``tol``, ``natural_frequency and damping``), then
#: the words after them (which say what is wrong: they hold ``must``)
_LEADING = re.compile(r"^(?P<names>[a-z][a-z0-9_]*(?: and [a-z][a-z0-9_]*)*)"
                      r"(?P<rest>(?: \([^)]*\))? (?:must|for) .*)$", re.S)
#: a paper name with its symbol: ``frequency (omega) must`` (to ``--omega (frequency) must``)
_SYMBOL = re.compile(r"^(?P<word>[a-z]+) \((?P<symbol>[a-z_]+)\)(?P<rest> must .*)$", re.S)


def in_option_words(message: str, parser, args) -> str:
    """``message`` with the API names it opens with replaced by the options typed.

    Args:
        message: the refusal's text (a ``ValueError``'s).
        parser: the command's argument parser (its options' destinations and flags).
        args: the parsed arguments (``given_options``: what was set).
    """
    flags = {a.dest: a.option_strings[-1] for a in parser._actions
             if a.option_strings and a.option_strings[-1].startswith("--")}
    given = set(getattr(args, "given_options", ()))

    def flag_of(name: str, typed: bool = True) -> str | None:
        dest = ALIASES.get(name, name)
        if dest in flags and (dest in given or not typed):
            return flags[dest]
        return None

    def in_degrees(name: str) -> str:
        """Where the option typed was the degrees one: the API's range and value are
        in radians, so the message keeps its words and says where the value came from."""
        dest = ALIASES.get(name, name) + "_deg"
        if dest not in flags or dest not in given:
            return ""
        value = getattr(args, dest, None)
        return f" (from {flags[dest]}" + ("" if value is None else f" {value:g}") + ")"

    m = _SYMBOL.match(message)
    if m and flag_of(m["symbol"]):
        return f"{flag_of(m['symbol'])} ({m['word']}){m['rest']}"
    if m and in_degrees(m["symbol"]):
        return message + in_degrees(m["symbol"])
    m = _LEADING.match(message)
    if not m:
        return message
    names = m["names"].split(" and ")
    if not any(flag_of(n) for n in names):         # one typed: all of them as options
        degrees = "".join(in_degrees(n) for n in names)
        return message + degrees
    return " and ".join(flag_of(n, False) or n for n in names) + m["rest"]

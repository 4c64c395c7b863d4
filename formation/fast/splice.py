"""Splice a generated phase's body into the step loop's source at one call site.

The generator writes each phase of a step (context, mode, control,
propagation, observation) as a function, then splices its body into the
step loop where it is called, instead of leaving numba to inline it: numba
inlines a function by deep-copying its IR, kernels and all, once per call
site, and the copies cost more compile time than typing the loop itself.

A phase's parameters become the call's arguments, its locals get a prefix of
the call site (so that two sites, or a local and a variable of the loop, never
meet), and its one ``return`` (its last statement, if any) becomes an
assignment to the call's targets. Names the phase only reads and does not
bind (kernels, ``np``, the slots' views ``D3``, ``T3``, ... that the loop cuts once per
candidate) are left as they are.
"""

from __future__ import annotations

import re

_DEF = re.compile(r"^def (\w+)\((.*)\):$")
_NAME = re.compile(r"(?<![\w.])[A-Za-z_]\w*")
#: a name the line binds: ``for x in``, or ``a, b = `` (spaces around ``=``: keyword arguments
#: of a call that goes on over lines have none, in the generator's style)
_BOUND = re.compile(r"^\s*(?:for\s+(\w+)\s+in\b|((?:[A-Za-z_]\w*)(?:\s*,\s*[A-Za-z_]\w*)*) = )")


class Phase:
    """One generated phase function: its name, parameters and body lines (indented 4).

    Parameters
    ----------
    lines : list of str
        The function's source lines: an optional decorator line, ``def name(...):`` on one
        line, then the body.
    """

    def __init__(self, lines: list[str]):
        lines = [line for line in lines if not line.startswith("@")]
        match = _DEF.match(lines[0])
        if match is None:
            raise ValueError(f"not a one-line def: {lines[0]!r}")
        self.name = match.group(1)
        self.params = [p.strip() for p in match.group(2).split(",") if p.strip()]
        self.body = [line for line in lines[1:] if line.strip()]
        self.locals = sorted({name for line in self.body if (m := _BOUND.match(line))
                              for group in m.groups() if group
                              for name in re.split(r"\s*,\s*", group)} - set(self.params))

    def views(self) -> set[str]:
        """The slot views (``D3``, ``T3``, ...) the body reads."""
        return {name for line in self.body for name in re.findall(r"\b[DTSW]\d+\b", line)}

    def spliced(self, args: list[str], targets: str | None, prefix: str, indent: str) -> list[str]:
        """The body at a call site: ``args`` for the parameters, locals
        prefixed with ``prefix``, ``return x`` as ``targets = x``, every line at ``indent``."""
        if len(args) != len(self.params):
            raise ValueError(f"{self.name} takes {self.params}, got {args}")
        names = {n: prefix + n for n in self.locals}
        out = []
        for param, arg in zip(self.params, args):
            if re.fullmatch(r"[A-Za-z_]\w*", arg):
                names[param] = arg
            else:                       # an expression (``state[5]``): evaluated once, here
                names[param] = prefix + param
                out.append(f"{indent}{prefix}{param} = {arg}")
        for n, line in enumerate(self.body):
            code, hash_, comment = line.partition("#")
            code = _NAME.sub(lambda m: names.get(m.group(0), m.group(0)), code)
            line = (code + hash_ + comment).rstrip()
            if line.lstrip().startswith("return "):
                if n != len(self.body) - 1 or not line.startswith("    return ") or targets is None:
                    raise ValueError(f"{self.name}: only a last, unconditional return is spliced")
                line = f"    {targets} = {line[len('    return '):]}"
            out.append(indent + line[4:])
        return out


_CALL = re.compile(r"^( *)(?:([\w, ]+?) = )?(_\w+)\(", re.M)


def _arguments(text: str, start: int) -> tuple[list[str], int]:
    """The comma-separated arguments of the call whose ``(`` is at ``start - 1``, and the
    index after its ``)``."""
    depth, args, current, i = 0, [], "", start
    while True:
        char = text[i]
        if char in "([":
            depth += 1
        elif char in ")]":
            if depth == 0:
                args.append(current)
                return [" ".join(a.split()) for a in args if a.strip()], i + 1
            depth -= 1
        if char == "," and depth == 0:
            args.append(current)
            current = ""
        else:
            current += char
        i += 1


def splice_calls(text: str, phases: dict[str, Phase]) -> str:
    """``text`` with every statement that calls one of ``phases`` (by function name) replaced
    by the phase's body; each call site's locals get their own prefix."""
    out, position, site = [], 0, 0
    for match in _CALL.finditer(text):
        phase = phases.get(match.group(3))
        if phase is None or match.start() < position:
            continue
        args, end = _arguments(text, match.end())
        prefix = f"{phase.name.strip('_')[0]}{site}_"
        site += 1
        out += [text[position:match.start()],
                "\n".join(phase.spliced(args, match.group(2), prefix, match.group(1)))]
        position = end
    return "".join(out) + text[position:]

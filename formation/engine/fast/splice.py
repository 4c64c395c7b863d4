"""Splice a generated phase's body into the step loop's source at each call site.

The generator writes each phase of a step (context, select, control,
propagate, observe) as a function, then splices its body into the step loop
where it is called, instead of leaving numba to inline it: numba inlines a
function by deep-copying its IR, kernels and all, once per call site, and
the copies cost more compile time than typing the loop itself.

A phase's parameters become the call's arguments, its locals get a prefix of
the call site (so that two sites, or a local and a variable of the loop, never
meet), and its one ``return`` (its last statement, if any) becomes an
assignment to the call's targets. Names the phase only reads and does not
bind (kernels, ``np``, the slots' views ``D3``, ``T3``, ... that the loop cuts
once per candidate) are left as they are. What cannot be spliced this way is
refused (:class:`ValueError`), never spliced wrong.
"""

from __future__ import annotations

import ast
import re
import textwrap

_DEF = re.compile(r"^def (\w+)\((.*)\):$")
#: a name, not an attribute (``r.shape``) nor a keyword argument's name (``f(n=1)``; an
#: assignment has spaces around its ``=``)
_NAME = re.compile(r"(?<![\w.])[A-Za-z_]\w*(?!\w|=(?!=))")
_RETURN = re.compile(r"(?:^|:)\s*return\b")


def _bound(body: list[str]) -> set[str]:
    """Every name the body binds (assignments, augmented assignments, ``for`` targets)."""
    tree = ast.parse(textwrap.dedent("\n".join(body)))
    return {node.id for node in ast.walk(tree)
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store)}


class Phase:
    """One generated phase function: its name, parameters and body lines (indented 4).

    Parameters
    ----------
    lines : list of str
        The function's source lines: ``def name(...):`` on one line, then the body.

    Raises
    ------
    ValueError
        The function binds one of its parameters, or returns anywhere but at its end.
    """

    def __init__(self, lines: list[str]):
        match = _DEF.match(lines[0])
        if match is None:
            raise ValueError(f"not a one-line def: {lines[0]!r}")
        self.name = match.group(1)
        self.params = [p.strip() for p in match.group(2).split(",") if p.strip()]
        self.body = [line for line in lines[1:] if line.strip()]
        bound = _bound(self.body)
        if bound & set(self.params):
            raise ValueError(f"{self.name} binds its parameters {sorted(bound & set(self.params))}"
                             ": the caller's variables would change")
        self.locals = sorted(bound)
        returns = [n for n, line in enumerate(self.body) if _RETURN.search(line.split("#")[0])]
        last = len(self.body) - 1
        unconditional = self.body[last].startswith("    return ")
        if returns not in ([], [last]) or (returns and not unconditional):
            raise ValueError(f"{self.name}: only a last, unconditional return is spliced")
        self.returns = bool(returns)

    def spliced(self, args: list[str], targets: str | None, prefix: str, indent: str) -> list[str]:
        """The body at a call site: ``args`` for the parameters, locals prefixed with
        ``prefix``, ``return x`` as ``targets = x``, every line at ``indent``."""
        if len(args) != len(self.params):
            raise ValueError(f"{self.name} takes {self.params}, got {args}")
        if (targets is not None) != self.returns:
            raise ValueError(f"{self.name} {'returns' if self.returns else 'returns nothing'}"
                             f", but the call assigns {targets or 'nothing'}")
        names = {n: prefix + n for n in self.locals}
        out = []
        for param, arg in zip(self.params, args):
            if re.fullmatch(r"[A-Za-z_]\w*", arg):
                names[param] = arg
            else:                       # an expression (``state[5]``): evaluated once, here
                names[param] = prefix + param
                out.append(f"{indent}{prefix}{param} = {arg}")
        for line in self.body:
            code, hash_, comment = line.partition("#")
            code = _NAME.sub(lambda m: names.get(m.group(0), m.group(0)), code)
            line = (code + hash_ + comment).rstrip()
            if line.startswith("    return "):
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
    by the phase's body; each call site's locals get their own prefix (the phase's name and
    the site's number).

    Raises
    ------
    ValueError
        A call is not a whole statement of its own (``x = _phase(...)`` or ``_phase(...)``).
    """
    out, position, site = [], 0, 0
    for match in _CALL.finditer(text):
        phase = phases.get(match.group(3))
        if phase is None or match.start() < position:
            continue
        args, end = _arguments(text, match.end())
        rest = text[end:text.find("\n", end)] if "\n" in text[end:] else text[end:]
        if rest.strip():
            raise ValueError(f"{phase.name}(...) is followed by {rest.strip()!r}: only a whole "
                             "statement is spliced")
        prefix = f"{phase.name.strip('_')}{site}_"
        site += 1
        out += [text[position:match.start()],
                "\n".join(phase.spliced(args, match.group(2), prefix, match.group(1)))]
        position = end
    spliced = "".join(out) + text[position:]
    left = [name for name in phases if re.search(rf"(?<![\w.]){name}\(", spliced)]
    if left:
        raise ValueError(f"calls of {left} that are not whole statements were not spliced")
    return spliced

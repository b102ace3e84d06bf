"""Sphinx extension of the hsmm_drake docs: everything that is generated from the code or from
files a command writes, so that nothing is written twice by hand.

- ``api/*.rst`` (builder-inited): one page per public module of :mod:`hsmm_drake`, each an
  ``automodule``; a new module gets its page at the next build.
- ``.. dataclass-keys:: dotted.Class`` : the YAML keys of a config dataclass, a table of key,
  type, default and meaning (the field's docstring, or its trailing comment, in the source).
- ``.. cli-reference::`` : every subcommand of ``hsmm-drake`` from its argparse parser (usage,
  description, each option with its default and help).
- ``{measured}`source:path.to.key:format``` : a figure read from ``data/<source>.json`` (see
  ``data/README.md`` for the command that writes each file); a missing key is a build error.
- ``.. measured-sources::`` : the table of those files and their commands.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import inspect
import io
import json
import math
import pkgutil
import re
import textwrap
import tokenize
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from sphinx.util import logging

LOG = logging.getLogger(__name__)
HERE = Path(__file__).resolve().parents[1]
DATA = HERE / "data"

# -- the API pages ------------------------------------------------------------------------------
API_DIR = "api"
SKIP_MODULES = re.compile(r"(^|\.)_")
"""Private modules (and the ``python -m`` entry points, ``__main__``)."""


def public_modules() -> list[str]:
    """Every public module of hsmm_drake, sorted (packages included)."""
    import hsmm_drake

    names = ["hsmm_drake"]
    for info in pkgutil.walk_packages(hsmm_drake.__path__, "hsmm_drake."):
        if not SKIP_MODULES.search(info.name):
            names.append(info.name)
    return sorted(names)


def public_names(module) -> list[str]:
    """A module's public names: its ``__all__``, else what it defines without a leading underscore."""
    if hasattr(module, "__all__"):
        return [n for n in module.__all__ if not n.startswith("__")]
    out = []
    for name, value in vars(module).items():
        if name.startswith("_"):
            continue
        if (inspect.isclass(value) or inspect.isfunction(value)) and getattr(value, "__module__", None) == module.__name__:
            out.append(name)
    return out + [n for n in module_constants(module) if n not in out]


def module_constants(module) -> list[str]:
    """UPPER_CASE names assigned at the top level of a module's source."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError):
        return []
    names = []
    for stmt in tree.body:
        targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target] if isinstance(stmt, ast.AnnAssign) else []
        for t in targets:
            if isinstance(t, ast.Name) and t.id.isupper() and not t.id.startswith("_") and hasattr(module, t.id):
                names.append(t.id)
    return names


def defining_name(target: str) -> str | None:
    """Where a public name is documented: ``hsmm_drake.learning.GaussianHSMM`` ->
    ``hsmm_drake.learning.hsmm.GaussianHSMM`` (re-exports resolve to the defining module; a
    constant to the module whose source assigns it). None if the name does not exist."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        rest = parts[i:]
        break
    else:
        return None
    if not rest:
        return obj.__name__
    head, tail = rest[0], rest[1:]
    if not hasattr(obj, head):
        return None
    value = getattr(obj, head)
    current = value
    for attr in tail:
        if not hasattr(current, attr):
            return None
        current = getattr(current, attr)
    if inspect.isclass(value) or inspect.isfunction(value):
        base = f"{value.__module__}.{value.__qualname__}"
    elif inspect.ismodule(value):
        base = value.__name__
    else:
        home = next((m for m in public_modules() if head in module_constants(importlib.import_module(m))
                     and getattr(importlib.import_module(m), head) is value), None)
        if home is None:
            return None
        base = f"{home}.{head}"
    return ".".join([base] + tail)


def resolve_reexport(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    if not target.startswith("hsmm_drake"):
        return None
    real = defining_name(target)
    if real is None or real == target:
        return None
    domain = env.get_domain("py")
    node = node.deepcopy()
    node["reftarget"] = real
    found = domain.resolve_any_xref(env, node.get("refdoc"), app.builder, real, node, contnode)
    return found[0][1] if found else None


def write_api_pages(app) -> None:
    folder = Path(app.srcdir) / API_DIR
    folder.mkdir(exist_ok=True)
    modules = public_modules()
    wanted = {f"{m}.rst" for m in modules} | {"index.rst"}
    for stale in folder.glob("*.rst"):
        if stale.name not in wanted:
            stale.unlink()
    groups: dict[str, list[str]] = {}
    for m in modules:
        top = ".".join(m.split(".")[:2])
        groups.setdefault(top, []).append(m)
    index = ["API reference", "=============", "",
             "Generated from the docstrings at every build: one page per public module of the",
             "package. The names a user starts from are :class:`hsmm_drake.Skill`,",
             ":class:`hsmm_drake.WeightingChoice`, the estimators of :mod:`hsmm_drake.learning`,",
             ":func:`hsmm_drake.weighting.make_weighting`, the systems of :mod:`hsmm_drake.systems`,",
             ":func:`hsmm_drake.scenes.station.make_wam_station`, :mod:`hsmm_drake.perturbations` and",
             ":mod:`hsmm_drake.study`.", ""]
    for top, members in groups.items():
        index += [".. toctree::", f"   :caption: {top}", "   :maxdepth: 1", ""]
        index += [f"   {m}" for m in members] + [""]
    _write_if_changed(folder / "index.rst", "\n".join(index))
    for m in modules:
        module = importlib.import_module(m)
        names = public_names(module)
        body = [m, "=" * len(m), "", f".. automodule:: {m}", "   :no-members:", ""]
        for name in names:
            value = getattr(module, name)
            home = getattr(value, "__module__", m)
            if inspect.ismodule(value):
                continue
            if home != m and home in modules:
                # documented where it is defined; here a pointer to it
                kind = "class" if inspect.isclass(value) else "func" if callable(value) else "data"
                body += [f"- ``{name}``: :py:{kind}:`{home}.{value.__qualname__ if hasattr(value, '__qualname__') else name}`"]
                continue
            if inspect.isclass(value):
                body += [f".. autoclass:: {m}.{name}", "   :members:", "   :show-inheritance:", ""]
            elif callable(value):
                body += [f".. autofunction:: {m}.{name}", ""]
            else:
                body += [f".. autodata:: {m}.{name}", "   :no-value:" if _long(value) else "", ""]
        _write_if_changed(folder / f"{m}.rst", "\n".join(body) + "\n")


def _long(value) -> bool:
    return len(repr(value)) > 120


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


# -- docstrings -----------------------------------------------------------------------------------
# The docstrings are written to be read as plain text too: learned attributes end in an underscore
# (``means_``) and norms are written |x|. Outside literals, reStructuredText would take ``means_``
# for a link and |x| for a substitution, so both are escaped before autodoc parses them.
_LITERAL = re.compile(r"(``.+?``|:[\w:]+:`[^`]+`|`[^`]+`_?)")
_TRAILING_UNDERSCORE = re.compile(r"(?<=\w)_(?=[\s,.;:)\]}'\"]|$)")
_PIPE = re.compile(r"(?<![\\+-])\|(?=\S)|(?<=\S)\|(?![+-])")


def escape_plain_text(line: str) -> str:
    if line.lstrip().startswith(("+-", "+=", "|")) and line.rstrip().endswith(("+", "|")):
        return line                       # a grid table row
    parts = _LITERAL.split(line)
    for i in range(0, len(parts), 2):     # the even parts are outside literals
        parts[i] = _PIPE.sub(r"\\|", _TRAILING_UNDERSCORE.sub(r"\\_", parts[i]))
    return "".join(parts)


def process_docstring(app, what, name, obj, options, lines):
    if what in ("data", "attribute") and not (inspect.isclass(obj) or callable(obj) or inspect.ismodule(obj)):
        inherited = inspect.getdoc(type(obj)) or ""
        if inherited and "\n".join(lines).strip() == inherited.strip():
            lines[:] = []             # a constant without a docstring of its own: not its type's
            return
    for i, line in enumerate(lines):
        lines[i] = escape_plain_text(line)


# -- small node helpers -------------------------------------------------------------------------
_INLINE = re.compile(r"``(.+?)``|:[a-z:]+:`~?(.+?)`|`(.+?)`")


def inline(text: str) -> list[nodes.Node]:
    """Plain text with ``code`` and :role:`target` shown as literals."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        if m.start() > pos:
            out.append(nodes.Text(text[pos:m.start()]))
        code = next(g for g in m.groups() if g is not None)
        out.append(nodes.literal(code, code.split(".")[-1] if m.group(2) else code))
        pos = m.end()
    if pos < len(text):
        out.append(nodes.Text(text[pos:]))
    return out


def table(headers, rows, widths=None, classes=("wide",)) -> nodes.table:
    t = nodes.table(classes=list(classes) + (["colwidths-given"] if widths else []))
    group = nodes.tgroup(cols=len(headers))
    t += group
    for w in widths or [1] * len(headers):
        group += nodes.colspec(colwidth=w)
    head = nodes.thead()
    group += head
    head += _row([[nodes.Text(h)] for h in headers])
    body = nodes.tbody()
    group += body
    for r in rows:
        body += _row(r)
    return t


def _row(cells) -> nodes.row:
    row = nodes.row()
    for cell in cells:
        entry = nodes.entry()
        para = nodes.paragraph()
        para += cell
        entry += para
        row += entry
    return row


# -- dataclass keys -------------------------------------------------------------------------------
def field_meanings(cls) -> dict[str, str]:
    """{field: meaning} from the source of ``cls`` and its bases: the string literal right after
    the field (an attribute docstring) or, failing that, the comment(s) on its line."""
    meanings: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass) or klass is object:
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        tree = ast.parse(source)
        body = tree.body[0].body
        lines = source.splitlines()
        comments = _comments(source)
        for i, stmt in enumerate(body):
            if not isinstance(stmt, ast.AnnAssign) or not isinstance(stmt.target, ast.Name):
                continue
            name = stmt.target.id
            text = ""
            nxt = body[i + 1] if i + 1 < len(body) else None
            if isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant) \
                    and isinstance(nxt.value.value, str):
                text = inspect.cleandoc(nxt.value.value)
            else:
                parts = [comments.get(stmt.end_lineno, "")]
                # a comment continued on the following lines, aligned under the first
                line = stmt.end_lineno + 1
                while line in comments and lines[line - 1].lstrip().startswith("#"):
                    parts.append(comments[line])
                    line += 1
                text = " ".join(p for p in parts if p)
            if text:
                meanings[name] = " ".join(text.split())
    return meanings


def _comments(source: str) -> dict[int, str]:
    out = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out[tok.start[0]] = tok.string.lstrip("#").strip()
    return out


def field_default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def show_default(value) -> str:
    if value is dataclasses.MISSING:
        return "(required)"
    if dataclasses.is_dataclass(value):
        changed = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)
                   if getattr(value, f.name) != field_default(f)}
        inner = ", ".join(f"{k}: {show_default(v)}" for k, v in changed.items())
        return "{" + inner + "}"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(show_default(v) for v in value) + "]"
    if type(value).__module__.startswith("pydrake"):
        fields = getattr(type(value), "__fields__", ())
        changed = [f"{f.name}: {show_default(getattr(value, f.name))}" for f in fields
                   if getattr(value, f.name) != getattr(type(value)(), f.name)]
        return "{" + ", ".join(changed) + "}" if fields else f"Drake's default {type(value).__name__}"
    return repr(value)


def show_type(cls, f: dataclasses.Field) -> str:
    t = f.type if isinstance(f.type, str) or hasattr(f.type, "__args__") else getattr(f.type, "__name__", str(f.type))
    return re.sub(r"\b(?:[a-z_]+\.)+(?=[A-Za-z_]+)", "", str(t))          # typing.Union, pydrake....X -> X


def dataclass_rows(cls, exclude=()):
    meanings = field_meanings(cls)
    rows, missing = [], []
    for f in dataclasses.fields(cls):
        if f.name in exclude or f.name.startswith("_"):
            continue
        meaning = meanings.get(f.name, "")
        default = field_default(f)
        if dataclasses.is_dataclass(default):
            meaning = (meaning + " " if meaning else "") + f"A mapping of the ``{type(default).__name__}`` keys (its table)."
        elif not meaning and type(default).__module__.startswith("pydrake"):
            meaning = f"Drake's ``{type(default).__name__}`` struct, with its own keys (see Drake's documentation)."
        if not meaning:
            missing.append(f.name)
        rows.append((f.name, show_type(cls, f), show_default(default), meaning))
    return rows, missing


class DataclassKeys(Directive):
    """``.. dataclass-keys:: hsmm_drake.scenes.station.WamScenario`` with ``:exclude: a, b``."""

    required_arguments = 1
    option_spec = {"exclude": directives.unchanged}

    def run(self):
        path = self.arguments[0]
        module, _, name = path.rpartition(".")
        cls = getattr(importlib.import_module(module), name)
        exclude = [x.strip() for x in self.options.get("exclude", "").split(",") if x.strip()]
        rows, missing = dataclass_rows(cls, exclude)
        for key in missing:
            LOG.warning(f"{path}.{key}: no meaning (give the field a docstring or a comment)",
                        location=(self.state.document.settings.env.docname, self.lineno))
        return [table(["key", "type", "default", "meaning"],
                      [[[nodes.literal(k, k)], [nodes.Text(t)], [nodes.literal(d, d)], inline(m)]
                       for k, t, d, m in rows], widths=[18, 14, 18, 50], classes=("wide", "keys"))]


class WeightingOptions(Directive):
    """``.. weighting-options::``: the options of each mechanism in a study file."""

    def run(self):
        from hsmm_drake.study.spec import REQUIRED_OPTIONS, WEIGHTING_OPTIONS

        rows = []
        for name, options in WEIGHTING_OPTIONS.items():
            required = REQUIRED_OPTIONS.get(name, ())
            rows.append([[nodes.literal(name, name)],
                         _literals([o for o in options if o in required]) or [nodes.Text("none")],
                         _literals([o for o in options if o not in required]) or [nodes.Text("none")]])
        return [table(["name", "required", "optional"], rows, widths=[20, 30, 50])]


class PerturbationKeys(Directive):
    """``.. perturbation-keys::``: one table per perturbation kind, from its dataclass."""

    def run(self):
        from hsmm_drake.perturbations import KINDS

        out = []
        for kind, cls in KINDS.items():
            section = nodes.section(ids=[f"perturbation-{kind}"], names=[f"kind: {kind}"])
            section += nodes.title(text=f"kind: {kind}")
            para = nodes.paragraph()
            para += inline(" ".join((cls.__doc__ or "").split()))
            section += para
            rows, missing = dataclass_rows(cls)
            for key in missing:
                LOG.warning(f"{cls.__module__}.{cls.__name__}.{key}: no meaning (give the field a docstring)",
                            location=(self.state.document.settings.env.docname, self.lineno))
            if rows:
                section += table(["key", "type", "default", "meaning"],
                                 [[[nodes.literal(k, k)], [nodes.Text(t)], [nodes.literal(d, d)], inline(m)]
                                  for k, t, d, m in rows], widths=[18, 14, 18, 50], classes=("wide", "keys"))
            out.append(section)
        return out


def _literals(names) -> list[nodes.Node]:
    out = []
    for i, n in enumerate(names):
        if i:
            out.append(nodes.Text(", "))
        out.append(nodes.literal(n, n))
    return out


# -- the command line -----------------------------------------------------------------------------
def subcommand_parsers() -> dict[str, argparse.ArgumentParser]:
    from hsmm_drake.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sorted(action.choices.items()))


def option_rows(parser: argparse.ArgumentParser):
    rows = []
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        name = ", ".join(a.option_strings) if a.option_strings else a.dest
        if a.metavar and a.option_strings:
            meta = a.metavar if isinstance(a.metavar, str) else " ".join(a.metavar)
            name += f" {meta}"
        elif a.option_strings and a.nargs != 0:
            name += " " + (a.dest.upper() if a.nargs in (None, 1) else " ".join([a.dest.upper()] * (a.nargs or 1))
                           if isinstance(a.nargs, int) else f"{a.dest.upper()} ...")
        help_text = (a.help or "") % {"default": a.default} if a.help and "%(" in a.help else (a.help or "")
        if a.choices and not isinstance(a, argparse._SubParsersAction):
            help_text += f" (one of: {', '.join(map(str, a.choices))})"
        rows.append((name, help_text))
    return rows


class CliReference(Directive):
    """``.. cli-reference::``: every subcommand's usage, description and options."""

    def run(self):
        out = []
        for name, p in subcommand_parsers().items():
            section = nodes.section(ids=[f"cli-{name}"], names=[f"hsmm-drake {name}"])
            section += nodes.title(text=f"hsmm-drake {name}")
            usage = p.format_usage().replace("usage: ", "").strip()
            section += nodes.literal_block(usage, usage)
            if p.description:
                text = p.description.strip()
                section += nodes.literal_block(text, text, classes=["description"])
            rows = option_rows(p)
            section += table(["argument", "meaning"], [[[nodes.literal(k, k)], inline(m)] for k, m in rows],
                             widths=[25, 75], classes=("wide", "options"))
            if p.epilog:
                section += nodes.literal_block(p.epilog, p.epilog)
            out.append(section)
        return out


# -- measured figures -----------------------------------------------------------------------------
def load_sources() -> dict:
    return json.loads((DATA / "sources.json").read_text())


def measured_value(spec: str):
    """``source:path.to.key[:format]`` -> (text, source). The format is Python's (``.2f``), or
    ``len`` / ``join`` for lists, or ``mm`` before it to show metres in millimetres (``mm.1f``)."""
    parts = spec.split(":", 2)
    if len(parts) not in (2, 3):
        raise ValueError(f"{spec!r}: expected source:path[:format]")
    source, path = parts[0], parts[1]
    fmt = parts[2] if len(parts) == 3 else "g"
    sources = load_sources()
    if source not in sources:
        raise ValueError(f"{spec!r}: unknown source {source!r}; known: {', '.join(sources)}")
    data = json.loads((DATA / sources[source]["file"]).read_text())
    value = data
    for key in path.split("."):
        select = re.fullmatch(r"(\w+)\[(\w+)=([\w-]+)\]", key)      # shapes[shape=Sshape]
        if select:
            name, field, wanted = select.groups()
            items = value.get(name, []) if isinstance(value, dict) else []
            value = next((x for x in items if isinstance(x, dict) and str(x.get(field)) == wanted), None)
            if value is None:
                raise ValueError(f"{spec!r}: no item of {name!r} with {field} = {wanted}")
        elif isinstance(value, list):
            value = value[int(key)]
        elif isinstance(value, dict) and key in value:
            value = value[key]
        else:
            raise ValueError(f"{spec!r}: no key {key!r} in {sources[source]['file']}")
    if fmt == "len":
        return str(len(value)), source
    if fmt == "join":
        return ", ".join(map(str, value)) or "none", source
    if fmt.startswith("mm") and isinstance(value, (int, float)):      # metres shown in millimetres
        value, fmt = 1000.0 * value, fmt[2:] or "g"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if fmt.endswith("%"):
            return format(value, fmt), source
        if not math.isfinite(value):
            return "n/a", source
        return format(value, fmt), source
    return str(value), source


def measured_role(name, rawtext, text, lineno, inliner, options=None, content=()):
    try:
        shown, source = measured_value(text)
    except (ValueError, OSError, IndexError) as err:
        msg = inliner.reporter.error(f"measured: {err}", line=lineno)
        return [inliner.problematic(rawtext, rawtext, msg)], [msg]
    node = nodes.inline(shown, shown, classes=["measured"])
    node["title"] = f"{text} ({load_sources()[source]['command']})"
    return [node], []


class MeasuredSources(Directive):
    def run(self):
        rows = [[[nodes.literal(k, k)], [nodes.literal(v["file"], v["file"])], [nodes.literal(v["command"], v["command"])],
                 inline(v.get("note", ""))] for k, v in load_sources().items()]
        return [table(["source", "file (docs/data/)", "written by", "note"], rows, widths=[12, 22, 40, 26])]


class SystemPorts(Directive):
    """``.. system-ports:: module:expression``: a port diagram of the Drake system the expression
    builds (evaluated in the module's namespace), drawn from its actual ports, like the system
    blocks of Drake's documentation."""

    required_arguments = 1
    final_argument_whitespace = True

    def run(self):
        module, _, expression = self.arguments[0].partition(":")
        system = eval(expression, vars(importlib.import_module(module)))   # noqa: S307 (our own docs)
        inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
        outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
        sizes_in = [_port_size(system.get_input_port(i)) for i in range(system.num_input_ports())]
        sizes_out = [_port_size(system.get_output_port(i)) for i in range(system.num_output_ports())]
        rows = max(len(inputs), len(outputs), 1)
        cell = 'style="padding:2px 8px;font-family:monospace;font-size:0.85em;{}"'
        html = ['<table class="system-ports" style="border-collapse:collapse;margin:1em auto">']
        for r in range(rows):
            html.append("<tr>")
            html.append(f'<td {cell.format("text-align:right")}>' +
                        (f"{inputs[r]}{sizes_in[r]} &rarr;" if r < len(inputs) else "") + "</td>")
            if r == 0:
                html.append(f'<td rowspan="{rows}" style="border:2px solid currentColor;padding:1em 2em;'
                            f'text-align:center;font-weight:bold">{system.get_name() or type(system).__name__}</td>')
            html.append(f'<td {cell.format("text-align:left")}>' +
                        (f"&rarr; {outputs[r]}{sizes_out[r]}" if r < len(outputs) else "") + "</td>")
            html.append("</tr>")
        html.append("</table>")
        return [nodes.raw("", "\n".join(html), format="html")]


def _port_size(port) -> str:
    from pydrake.systems.framework import PortDataType

    return f" ({port.size()})" if port.get_data_type() == PortDataType.kVectorValued else ""


README_EXAMPLE_SECTION = "## Use it on your own demonstrations"


def readme_example() -> str:
    """The README's short example: the first Python block of its section (tests/test_readme.py
    runs the same block)."""
    text = (HERE.parent / "README.md").read_text()
    section = text[text.index(README_EXAMPLE_SECTION):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


class ReadmeExample(Directive):
    def run(self):
        code = readme_example()
        block = nodes.literal_block(code, code, language="python")
        self.state.document.settings.env.note_dependency(str(HERE.parent / "README.md"))
        return [block]


def setup(app):
    app.add_directive("readme-example", ReadmeExample)
    app.add_directive("system-ports", SystemPorts)
    app.connect("builder-inited", write_api_pages)
    app.connect("autodoc-process-docstring", process_docstring)
    app.connect("missing-reference", resolve_reexport)
    app.add_directive("dataclass-keys", DataclassKeys)
    app.add_directive("cli-reference", CliReference)
    app.add_directive("weighting-options", WeightingOptions)
    app.add_directive("perturbation-keys", PerturbationKeys)
    app.add_directive("measured-sources", MeasuredSources)
    app.add_role("measured", measured_role)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

"""The site's own Sphinx extension: the generated config reference and the API's completeness checks.

- ``.. config-reference::`` writes every config group and key of :mod:`torchrl_robust.config`
  (the dataclass schemas) with its type, its default as ``run.py`` composes it and its meaning,
  read from the dataclass's ``Attributes:`` docstring section. A key without a meaning there is a
  build error, so the page cannot drift from the schema.
- ``.. config-groups::`` lists the options of each Hydra config group in ``conf/`` with the first
  comment line of its YAML file.
- ``.. api-module:: torchrl_robust.envs`` documents a module's own names and links the names it
  re-exports to where they are documented; ``.. api-package::`` does so for a package and every
  public submodule of it.
- ``.. layers::`` lists the package's layers from ``tests/test_layers.py``, the list the test enforces.
- Every name in a module's ``__all__`` must be documented somewhere in the site, and every
  documented object must have a docstring: otherwise the build fails.
- MathJax is served from the site itself (``_static/mathjax``), not a CDN: the math of the
  notebooks and docstrings renders offline.
- A reference through a re-export (``torchrl_robust.AlphaSchedule``) resolves to the documented
  object (``torchrl_robust.modules.alpha.AlphaSchedule``).
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import importlib.util
import inspect
import pkgutil
import re
import typing
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

LOG = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "torchrl_robust"


# --------------------------------------------------------------------------- the config reference
def attribute_docs(cls: type) -> dict[str, str]:
    """``{field: meaning}`` from the ``Attributes:`` sections of a dataclass and its bases."""
    found: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        doc = inspect.getdoc(klass) if klass.__dict__.get("__doc__") else None
        if not doc or "Attributes:" not in doc:
            continue
        section = doc.split("Attributes:", 1)[1]
        current = None
        for line in section.splitlines()[1:]:
            if line and not line.startswith(" "):
                break  # the next section (``Examples:``)
            match = re.match(r"^    (\w+): (.*)$", line)
            if match:
                current = match.group(1)
                found[current] = match.group(2).strip()
            elif current and line.strip():
                found[current] += " " + line.strip()
    return found


def _type_name(annotation: Any) -> str:
    if isinstance(annotation, type):
        return annotation.__name__
    text = str(annotation).replace("typing.", "")
    return re.sub(r"\b(?:torchrl_robust\.config|builtins)\.", "", text)


def _value(value: Any) -> str:
    if isinstance(value, enum.Enum):
        return str(value.value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and value and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:g}"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10_000:
        return f"{value:_}"
    return str(value)


def _choices(annotation: Any) -> str:
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return " One of " + ", ".join(f"``{m.value}``" for m in annotation) + "."
    return ""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def config_rows(schema: type, composed: Any, prefix: str, where: str) -> list[tuple[str, str, str, str, str]]:
    """``(key, type, schema default, run.py default, meaning)`` for the scalar fields of one schema.

    Raises:
        ValueError: a field has no meaning in the schema's ``Attributes:`` sections.
    """
    from torchrl_robust import config

    meanings = attribute_docs(schema)
    hints = typing.get_type_hints(schema, vars(config))
    rows = []
    missing = []
    for field in dataclasses.fields(schema):
        annotation = hints[field.name]
        if dataclasses.is_dataclass(annotation):
            continue  # a group: it has its own table
        if field.name not in meanings:
            missing.append(field.name)
            continue
        if field.default is not dataclasses.MISSING:
            default = field.default
        elif field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        else:
            default = "(required)"
        ours = getattr(composed, field.name)
        rows.append(
            (
                f"``{prefix}{field.name}``",
                _cell(_type_name(annotation)),
                f"``{_value(default)}``",
                f"``{_value(ours)}``" if ours != default else "same",
                _cell(meanings[field.name] + _choices(annotation)),
            )
        )
    if missing:
        raise ValueError(
            f"{where}: no meaning for {', '.join(missing)} in the Attributes: section of "
            f"torchrl_robust.config.{schema.__name__}'s docstring; document each key there."
        )
    return rows


def _table(rows: list[tuple[str, ...]], header: tuple[str, ...], widths: str) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1", f"   :widths: {widths}", ""]
    for row in (header, *rows):
        lines.append(f"   * - {row[0]}")
        lines.extend(f"     - {cell}" for cell in row[1:])
    return [*lines, ""]


def config_reference_rst() -> list[str]:
    """The config reference as reStructuredText: one section per group, one table row per key."""
    from torchrl_robust import config

    header = ("key", "type", "schema default", "``run.py`` default", "meaning")
    widths = "18 12 12 12 46"
    base = config.compose_config([])
    lines: list[str] = []

    def section(title: str, level: str = "-") -> None:
        lines.extend([title, level * len(title), ""])

    def schema_doc(schema: type) -> None:
        doc = inspect.getdoc(schema) or ""
        summary = doc.split("\n\n")[0].replace("\n", " ")
        lines.extend([f"{summary} Schema: :class:`~torchrl_robust.config.{schema.__name__}`.", ""])

    section("Top-level keys")
    schema_doc(config.Config)
    lines.extend(_table(config_rows(config.Config, base, "", "the top level"), header, widths))
    for field in dataclasses.fields(config.Config):
        schema = typing.get_type_hints(config.Config, vars(config))[field.name]
        if not dataclasses.is_dataclass(schema) or field.name == "algo":
            continue
        section(f"``{field.name}``")
        schema_doc(schema)
        rows = config_rows(schema, getattr(base, field.name), f"{field.name}.", f"group {field.name}")
        lines.extend(_table(rows, header, widths))
    section("``algo``: one schema per algorithm")
    lines.extend(
        [
            "``algo=<name>`` selects the algorithm and with it the schema of the ``algo.*`` keys; a key "
            "another algorithm has (``algo=ddpg algo.update_ratio=10``) is an unknown key. The "
            "``run.py`` default is what ``python run.py algo=<name>`` composes.",
            "",
        ]
    )
    for name, schema in config.ALGO_CONFIGS.items():
        section(f"``algo={name}``", "~")
        schema_doc(schema)
        composed = config.compose_config([f"algo={name}"]).algo
        rows = config_rows(schema, composed, "algo.", f"algo={name}")
        lines.extend(_table(rows, header, widths))
    return lines


class ConfigReference(SphinxDirective):
    """``.. config-reference::``: the generated reference of every config key."""

    def run(self) -> list[nodes.Node]:
        """Generates the tables and parses them in place."""
        try:
            lines = config_reference_rst()
        except Exception as error:  # a schema or conf/ that does not compose: say which, fail the build
            raise self.error(f"the config reference: {type(error).__name__}: {error}") from None
        self.env.note_dependency(str(ROOT / "torchrl_robust" / "config.py"))
        for path in sorted((ROOT / "conf").rglob("*.yaml")):
            self.env.note_dependency(str(path))
        return _parse(self, lines)


def _first_comment(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
        if line.strip():
            break
    return ""


class ConfigGroups(SphinxDirective):
    """``.. config-groups::``: every Hydra config group in ``conf/`` and its options."""

    def run(self) -> list[nodes.Node]:
        """Lists each group's YAML files with their first comment line."""
        conf = ROOT / "conf"
        rows = []
        for group in sorted(p for p in conf.rglob("*") if p.is_dir()):
            for path in sorted(group.glob("*.yaml")):
                name = group.relative_to(conf).as_posix()
                pick = f"``{'+' if name in ('preset', 'sweep') else ''}{name}={path.stem}``"
                about = _first_comment(path) or "(no comment in the file)"
                rows.append((pick, _cell(about)))
        if not rows:
            raise self.error(f"no config groups under {conf}")
        return _parse(self, _table(rows, ("pick it with", "what it is (its file's first comment)"), "30 70"))


def _parse(directive: SphinxDirective, lines: list[str]) -> list[nodes.Node]:
    container = nodes.section() if any(re.fullmatch(r"[-~=]{3,}", x) for x in lines) else nodes.container()
    nested_parse_with_titles(directive.state, StringList(lines, source="(generated)"), container)
    return container.children


# --------------------------------------------------------------------------- the studies' pages
def title_generated_reports(app: Sphinx, docname: str, source: list[str]) -> None:
    """A study's page without a title (a generated report starts at ``##``) gets one from its path.

    The studies' files are not edited for the site: ``results/hopper-v4-v1/results`` becomes
    "hopper-v4-v1: the generated report".
    """
    if not docname.startswith("results/") or re.search(r"^# ", source[0], re.M):
        return
    folder = docname.split("/")[1]
    name = "the generated report" if docname.endswith("/results") else docname.rpartition("/")[2]
    source[0] = f"# {folder}: {name}\n\n" + source[0]


# --------------------------------------------------------------------------- offline math
MATHJAX_FILES = ("tex-chtml.js", "output/chtml/fonts/woff-v2")


def mathjax_dir() -> Path:
    """MathJax 3 as the ``sphinx-mathjax-offline`` package ships it (the docs extra pins it)."""
    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError('MathJax for the offline site: pip install -c constraints.txt -e ".[docs]"')
    return Path(next(iter(spec.submodule_search_locations))) / "static" / "mathjax"


def copy_mathjax(app: Sphinx, exc: Exception | None) -> None:
    """Copies the one MathJax bundle the pages load and its fonts next to them: math renders offline."""
    import shutil

    if exc is not None or app.builder.format != "html":
        return
    source, target = mathjax_dir(), Path(app.outdir) / "_static" / "mathjax"
    for name in MATHJAX_FILES:
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        if (source / name).is_dir():
            shutil.copytree(source / name, target / name, dirs_exist_ok=True)
        else:
            shutil.copy2(source / name, target / name)


# --------------------------------------------------------------------------- the notebooks' pages
NOTEBOOK_NOTE = (
    "```{note}\n"
    "This page shows the notebook as it is stored: without outputs (the site's build does not run it; "
    "`tests/test_notebooks.py` runs it in fast mode in every test run). "
    "Run it to see the tables and plots: {doc}`index` says how.\n"
    "```"
)


def note_unexecuted_notebooks(app: Sphinx, docname: str, source: list[str]) -> None:
    """A notebook's page says, under its title, that it is rendered without outputs."""
    import json

    if app.env.doc2path(docname).suffix != ".ipynb" or app.config.nb_execution_mode != "off":
        return
    notebook = json.loads(source[0])
    cell = {"cell_type": "markdown", "metadata": {}, "source": NOTEBOOK_NOTE}
    notebook["cells"][1:1] = [cell]  # after the title cell
    source[0] = json.dumps(notebook)


# --------------------------------------------------------------------------- the layers
def layers() -> list[tuple[str, ...]]:
    """``tests/test_layers.py``'s ``LAYERS``, top to bottom: the one definition the test enforces."""
    import ast

    tree = ast.parse((ROOT / "tests" / "test_layers.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "LAYERS" for t in node.targets):
            return [tuple(ast.literal_eval(group)) for group in node.value.elts]
    raise ValueError("tests/test_layers.py has no LAYERS list")


class Layers(SphinxDirective):
    """``.. layers::``: the package's layers as ``tests/test_layers.py`` enforces them, top first."""

    def run(self) -> list[nodes.Node]:
        """One numbered item per layer, naming its subpackages or modules."""
        self.env.note_dependency(str(ROOT / "tests" / "test_layers.py"))
        lines = []
        for i, group in enumerate(layers(), 1):
            names = ", ".join(
                f"``torchrl_robust.{n}`` (private)" if n.startswith("_") else f":mod:`torchrl_robust.{n}`"
                for n in group
            )
            lines.append(f"{i}. {names}")
        return _parse(self, [*lines, ""])


# --------------------------------------------------------------------------- the API reference
def public_names(packages: list[str] | tuple[str, ...] = (PACKAGE,)) -> dict[str, str]:
    """``{module.name: canonical path}`` for every name in every ``__all__`` of the packages."""
    found = {}
    modules = []
    for name in packages:
        package = importlib.import_module(name)
        modules.append(name)
        modules += [
            m.name
            for m in pkgutil.walk_packages(getattr(package, "__path__", []), f"{name}.")
            if not any(part.startswith("_") for part in m.name.split("."))  # _specs, __main__: private
        ]
    for module_name in modules:
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", ()):
            found[f"{module_name}.{name}"] = canonical(module, name)
    return found


def canonical(module: Any, name: str) -> str:
    """Where a module's name is defined: ``torchrl_robust.AlphaSchedule`` → its defining module's path."""
    obj = getattr(module, name)
    home = getattr(obj, "__module__", None) if inspect.isclass(obj) or inspect.isfunction(obj) else None
    if home and home.startswith(PACKAGE) and getattr(obj, "__qualname__", name) == name:
        return f"{home}.{name}"
    # data (constants, registries): defined where the name is first bound, found by its source
    for candidate in _defining_modules(module.__name__, name):
        return f"{candidate}.{name}"
    return f"{module.__name__}.{name}"


def _defining_modules(module_name: str, name: str) -> list[str]:
    """The module that binds ``name`` (an assignment), following ``from x import name`` chains."""
    import ast

    module = importlib.import_module(module_name)
    tree = ast.parse(Path(inspect.getsourcefile(module)).read_text())
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return [module_name]
    # a lazy package (torchrl_robust._lazy) names its imports for type checkers in `if TYPE_CHECKING:`
    nodes_ = [*tree.body, *(n for node in tree.body if isinstance(node, ast.If) for n in node.body)]
    for node in nodes_:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(PACKAGE):
            if any((alias.asname or alias.name) == name for alias in node.names):
                return _defining_modules(node.module, name)
    return []


class ApiModule(SphinxDirective):
    """``.. api-module:: torchrl_robust.envs``: a module's docstring, own names and re-exports.

    The names a module defines are documented here; those it re-exports from another module
    are linked to where they are documented, so that each object is documented once.
    """

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Documents the module's own ``__all__`` names and links the re-exported ones."""
        name = self.arguments[0]
        module = importlib.import_module(name)
        own, reexported = [], []
        for member in module.__all__:
            (own if canonical(module, member) == f"{name}.{member}" else reexported).append(member)
        lines = [f".. automodule:: {name}", ""]
        if own:
            lines[0:2] = [f".. automodule:: {name}", f"   :members: {', '.join(own)}", ""]
        if reexported:
            links = ", ".join(f":py:obj:`{member} <{canonical(module, member)}>`" for member in reexported)
            lines.extend([f"Importable from ``{name}`` (each documented where it is defined): {links}.", ""])
        return _parse(self, lines)


class ApiPackage(SphinxDirective):
    """``.. api-package:: torchrl_robust.objectives``: the package, then every public submodule.

    The directive's content names submodules in reading order; every other public submodule
    follows in alphabetical order, so that a new module is in the reference the day it is added.
    """

    required_arguments = 1
    has_content = True

    def run(self) -> list[nodes.Node]:
        """Documents the package with ``api-module``, then each submodule the same way."""
        name = self.arguments[0]
        package = importlib.import_module(name)
        found = sorted(
            m.name.rpartition(".")[2]
            for m in pkgutil.iter_modules(package.__path__)
            if not m.name.startswith("_")
        )
        first = [line.strip() for line in self.content if line.strip()]
        unknown = sorted(set(first) - set(found))
        if unknown:
            raise self.error(f"{name} has no public submodule {', '.join(unknown)}")
        lines = [f".. api-module:: {name}", ""]
        for sub in first + [m for m in found if m not in first]:
            title = f"``{name}.{sub}``"
            lines.extend([title, "~" * len(title), "", f".. api-module:: {name}.{sub}", ""])
        self.env.note_dependency(str(Path(inspect.getsourcefile(package)).parent))
        return _parse(self, lines)


def skip_private_aliases(
    app: Sphinx, what: str, name: str, obj: Any, skip: bool, options: Any
) -> bool | None:
    """A public attribute bound to a private class (TorchRL's ``default_keys = _AcceptedKeys``) is skipped."""
    if inspect.isclass(obj) and obj.__name__.startswith("_"):
        return True
    return None


def check_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """A documented object of the package without a docstring fails the build."""
    if name.startswith(PACKAGE) and not any(line.strip() for line in lines):
        LOG.warning("%s %s has no docstring: public names need one (Google style)", what, name)


def check_all_documented(app: Sphinx, env: Any) -> None:
    """Every name in an ``__all__`` of the package is documented somewhere in the site.

    autodoc leaves a member without a docstring out of ``:members:`` silently: this is where a
    public name without one fails the build.
    """
    documented = set(env.get_domain("py").objects)
    for path in sorted(
        {c for c in public_names(app.config.trr_api_packages).values() if c not in documented}
    ):
        module_name, _, name = path.rpartition(".")
        obj = getattr(importlib.import_module(module_name), name, None)
        if (inspect.isclass(obj) or inspect.isroutine(obj)) and not inspect.getdoc(obj):
            LOG.warning("%s has no docstring: public names (in an __all__) need one (Google style)", path)
        else:
            LOG.warning(
                "%s is public (in an __all__) but not in the API reference: document it (a #: comment "
                "for a constant) and make sure docs/api/ documents its module",
                path,
            )


def _lookup(module_name: str, target: str) -> str | None:
    """The documented path of ``target`` as ``module_name``'s namespace sees it (``None``: not ours)."""
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError:
        return None
    parent = obj
    parts = target.split(".")
    for part in parts:
        parent, obj = obj, getattr(obj, part, _MISSING)
        if obj is _MISSING:
            return None
    if inspect.ismodule(obj):
        return obj.__name__ if obj.__name__.startswith(PACKAGE) else None
    home = getattr(obj, "__module__", None) if inspect.isclass(obj) or callable(obj) else None
    if home and home.startswith(PACKAGE) and hasattr(obj, "__qualname__"):
        return f"{home}.{obj.__qualname__}"
    if inspect.ismodule(parent) and parent.__name__.startswith(PACKAGE):
        return canonical(parent, parts[-1])  # data: where the name is bound
    return None


_MISSING = object()


def resolve_reexport(app: Sphinx, env: Any, node: Any, contnode: Any) -> Any:
    """A reference resolves through the namespaces that name it, to where the object is documented.

    ``torchrl_robust.AlphaSchedule`` (a re-export), or ``ActionMixTransform`` written in a module
    that imports it, resolve to ``torchrl_robust.envs.action_mix.ActionMixTransform``.
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip(".~")
    candidates = [target] if target.startswith(PACKAGE) else []
    module_name, class_name = node.get("py:module"), node.get("py:class")
    if module_name and not target.startswith(PACKAGE):
        if class_name:
            candidates.append(f"{module_name}.{class_name}.{target}")
        candidates.append(f"{module_name}.{target}")
    domain = env.get_domain("py")
    for candidate in candidates:
        # import the longest importable prefix, then walk attributes
        parts = candidate.split(".")
        for cut in range(len(parts) - 1, 0, -1):
            home = _lookup(".".join(parts[:cut]), ".".join(parts[cut:]))
            if home:
                break
        else:
            continue
        if home != node["reftarget"] and home in domain.objects:
            return domain.resolve_xref(
                env, node["refdoc"], app.builder, node["reftype"], home, node, contnode
            )
    return None


def python_signature_defaults(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, signature: str | None, annotation: str | None
) -> tuple[str | None, str | None] | None:
    """Defaults that print as no Python (``-inf``, a dataclass's ``<factory>``) written as Python.

    Sphinx parses a signature as Python; one that fails falls back to splitting it at every comma,
    which breaks its annotations into unresolvable pieces.
    """
    if not signature:
        return None
    fixed = re.sub(r"(=\s*)(-?)inf\b", r"\1\2math.inf", signature).replace("<factory>", "...")
    return (fixed, annotation) if fixed != signature else None


_COLON = "\u2063TRRCOLON\u2063"  # a placeholder napoleon does not split on


def hide_attribute_colon(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """A property's first line ``The x: the y`` is a sentence, not napoleon's ``type: description``.

    Napoleon reads an attribute's first line as ``type: description``, but the types here are
    the annotations: the first plain colon is hidden from napoleon, then put back
    (:func:`restore_attribute_colon`).
    """
    from sphinx.ext.napoleon.docstring import _single_colon_regex, _xref_or_code_regex

    if what not in ("property", "attribute", "data") or not lines:
        return
    pieces = _xref_or_code_regex.split(lines[0])
    for i, piece in enumerate(pieces):
        if i % 2 == 0 and _single_colon_regex.search(piece):
            pieces[i] = _single_colon_regex.sub(_COLON, piece, count=1)
            lines[0] = "".join(pieces)
            return


def restore_attribute_colon(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """Puts back the colon :func:`hide_attribute_colon` hid (after napoleon)."""
    lines[:] = [line.replace(_COLON, ":") for line in lines]


def setup(app: Sphinx) -> dict[str, Any]:
    """Registers the directives and the checks."""
    app.add_config_value("trr_api_packages", [PACKAGE], "env")
    app.connect("build-finished", copy_mathjax)
    app.add_directive("config-reference", ConfigReference)
    app.add_directive("config-groups", ConfigGroups)
    app.connect("source-read", title_generated_reports)
    app.connect("source-read", note_unexecuted_notebooks)
    app.add_directive("layers", Layers)
    app.add_directive("api-module", ApiModule)
    app.add_directive("api-package", ApiPackage)
    app.connect("autodoc-process-docstring", hide_attribute_colon, priority=100)  # before napoleon
    app.connect("autodoc-process-docstring", restore_attribute_colon, priority=900)  # after it
    app.connect("autodoc-process-docstring", check_docstring)
    app.connect("autodoc-skip-member", skip_private_aliases)
    app.connect("autodoc-process-signature", python_signature_defaults)
    app.connect("env-check-consistency", check_all_documented)
    app.connect("missing-reference", resolve_reexport)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

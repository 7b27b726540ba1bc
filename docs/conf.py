"""Sphinx configuration for the ilrl documentation."""

from __future__ import annotations

import importlib
import inspect
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import ilrl  # noqa: E402

project = "ilrl"
author = "ilrl developers"
release = ilrl.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.intersphinx",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

# Tutorials run at every build; CI builds in smoke mode (fewer episodes and
# samples). ILRL_DOCS_FULL=1 runs them at full size.
if os.environ.get("ILRL_DOCS_FULL") != "1":
    os.environ["ILRL_SMOKE"] = "1"
os.environ.setdefault("MPLBACKEND", "Agg")
sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "remove_config_comments": True,
    # Tutorials in the order of their file names, 01 to 05 (the default sorts
    # them by their number of lines).
    "within_subsection_order": "FileNameSortKey",
    # A tutorial's output depends on ilrl's code and on ILRL_DOCS_FULL, not
    # only on its own text, so every build runs every tutorial (in smoke mode
    # they take seconds) instead of reusing the pages of an earlier build.
    "run_stale_examples": True,
}
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
myst_enable_extensions = ["dollarmath", "amsmath"]
exclude_patterns = ["_build", "tutorials/README.rst"]

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Types only for documented parameters: a settings table's keys are listed by
# _table_keys, not as the parameters of pydantic's generated __init__.
autodoc_typehints_description_target = "documented"
# Heavy optional dependencies need not be importable to build the API pages.
autodoc_mock_imports: list[str] = []
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# Every cross-reference must resolve, to ilrl's own pages or through intersphinx.
nitpicky = True

# ilrl's private names have no page; a reference to one renders as code.
# PyBullet publishes no Sphinx docs (its manual is a PDF), so nothing to link to.
nitpick_ignore_regex = [
    (r"py:\w+", r"(ilrl(\.\w+)*\.)?_\w+(\.\w+)*"),
    (r"py:\w+", r"pybullet(_utils|_data)?(\..*)?"),
    # pydantic's docs are not Sphinx (MkDocs): no inventory to link to.
    (r"py:\w+", r"(pydantic(_core)?|annotated_types)(\..*)?"),
]

# Links to other projects' docs, resolved OFFLINE: the build never fetches an
# objects.inv (CI has no internet). The inventories in _inventories/ are small
# and hand-made by _inventories/make_inventories.py: they list only what ilrl
# references, at the URIs those objects have on the real sites below. Add an
# object there when a new reference fails with "reference target not found".
intersphinx_mapping = {
    "python": ("https://docs.python.org/3/", "_inventories/python.inv"),
    "numpy": ("https://numpy.org/doc/stable/", "_inventories/numpy.inv"),
    "torch": ("https://docs.pytorch.org/docs/stable/", "_inventories/torch.inv"),
    "gpytorch": ("https://docs.gpytorch.ai/en/stable/", "_inventories/gpytorch.inv"),
    "botorch": ("https://botorch.readthedocs.io/en/stable/", "_inventories/botorch.inv"),
    "gymnasium": ("https://gymnasium.farama.org/", "_inventories/gymnasium.inv"),
    "matplotlib": ("https://matplotlib.org/stable/", "_inventories/matplotlib.inv"),
    "hmmlearn": ("https://hmmlearn.readthedocs.io/en/stable/", "_inventories/hmmlearn.inv"),
}

html_theme = "furo"
html_title = f"ilrl {release}"


# ---------------------------------------------------------------------------
# Cross-references that autodoc writes but Sphinx cannot resolve by itself.
#
# * Type hints name classes where they are *defined* (torch.nn.modules.module.Module,
#   gpytorch.kernels.kernel.Kernel), but projects document them where they are
#   *exported* (torch.nn.Module, gpytorch.kernels.Kernel). Same for ilrl's
#   re-exports (ilrl.models.MixtureQModel is documented in ilrl.models.mixture).
# * With ``from __future__ import annotations``, the parameters of a class's
#   ``__init__`` reach the description as bare strings ("Tensor", "Model").
#
# Both are resolved by importing the name (bare names in the module being
# documented), then trying the object's defining path and each shorter path that
# is the *same object* (checked by identity), locally and through intersphinx.


def _import_dotted(path: str):
    """The object at a dotted ``path`` (longest importable module, then attributes)."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


# Bare names that modules import only under ``if TYPE_CHECKING:``, so that they
# cannot be found by importing the module being documented.
TYPE_CHECKING_NAMES = {"Axes": "matplotlib.axes.Axes", "Figure": "matplotlib.figure.Figure"}


def _candidate_names(target: str, module: str | None) -> list[str]:
    if target in TYPE_CHECKING_NAMES:
        return [TYPE_CHECKING_NAMES[target]]
    obj = _import_dotted(target) if "." in target else None
    if obj is None and module:
        obj = _import_dotted(f"{module}.{target}")
    qualname = getattr(obj, "__qualname__", None)
    defined_in = getattr(obj, "__module__", None)
    if not isinstance(qualname, str) or not isinstance(defined_in, str) or "<" in qualname:
        return []
    parts = defined_in.split(".")
    names = [f"{defined_in}.{qualname}"]
    for cut in range(len(parts) - 1, 0, -1):
        shorter = f"{'.'.join(parts[:cut])}.{qualname}"
        if _import_dotted(shorter) is obj:
            names.append(shorter)
    return [n for n in names if n != target]


def _resolve_by_import(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    from sphinx.ext.intersphinx import missing_reference

    domain = env.domains["py"]
    for name in _candidate_names(node["reftarget"], node.get("py:module")):
        retry = node.deepcopy()
        retry["reftarget"] = name
        found = domain.resolve_xref(
            env, node["refdoc"], app.builder, node["reftype"], name, retry, contnode
        ) or missing_reference(app, env, retry, contnode)
        if found is not None:
            return found
    return _resolve_field_to_class(app, env, node, contnode)


def _resolve_field_to_class(app, env, node, contnode):
    """``:attr:`x``` for a field documented in its class's ``Args:``: link the class.

    Dataclass fields and ``__init__`` arguments have no entry of their own, but
    the class documents them; only a dataclass field or ``__init__`` argument of
    an ilrl class qualifies. Likewise ``:data:`X``` for an ilrl module constant
    without a ``#:`` comment links its module.
    """
    target = node["reftarget"]
    module, owner = node.get("py:module"), node.get("py:class")
    if node["reftype"] == "data" and module and module.startswith("ilrl."):
        # An undocumented module constant: link its module.
        path = target if target.startswith("ilrl.") else f"{module}.{target}"
        parent, _, attr = path.rpartition(".")
        if hasattr(_import_dotted(parent), attr):
            return env.domains["py"].resolve_xref(
                env, node["refdoc"], app.builder, "mod", parent, node, contnode
            )
        return None
    if node["reftype"] != "attr":
        return None
    if "." in target:
        owner_path, field = target.rsplit(".", 1)
        if module and not owner_path.startswith("ilrl."):
            owner_path = f"{module}.{owner_path}"
    elif module and owner:
        owner_path, field = f"{module}.{owner}", target
    else:
        return None
    cls = _import_dotted(owner_path)
    fields = getattr(cls, "__dataclass_fields__", {})
    if not (inspect.isclass(cls) and owner_path.startswith("ilrl.")):
        return None
    try:
        parameters = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        parameters = {}
    if field not in fields and field not in parameters:
        return None
    return env.domains["py"].resolve_xref(
        env, node["refdoc"], app.builder, "class", owner_path, node, contnode
    )


def _skip_private_bases(app, name, obj, options, bases):
    """Show a private base class's own bases instead (it has no page to link to)."""
    result = []
    pending = list(bases)
    while pending:
        base = pending.pop(0)
        if inspect.isclass(base) and base.__name__.startswith("_"):
            pending[:0] = [b for b in base.__bases__ if b is not object]
        elif base not in result:
            result.append(base)
    bases[:] = result


def _no_inline_attribute_type(app, what, name, obj, options, lines):
    """Keep napoleon from reading an ilrl attribute's first words as its type.

    For attributes and properties, napoleon takes ``X: Y`` on the first line as
    "type X, description Y", so "The width of the encoding: ..." would render
    as a (broken) type. ilrl's types come from annotations, never from that
    inline form, so for ilrl objects the docstring is put behind an empty rST
    comment, which napoleon reads as the first line and which renders as nothing.
    """
    if what in ("attribute", "property", "data") and name.startswith("ilrl.") and lines:
        lines[:0] = ["..", ""]


def _no_prose_return_type(app, what, name, obj, options, lines):
    """Undo napoleon's reading of a ``Returns:`` sentence with a colon as a type.

    ``Returns: The trained library. Training is deterministic: ...`` gives
    ``:rtype: The trained library. Training is deterministic``. A type never
    contains a sentence, so such an ``:rtype:`` goes back into ``:returns:``
    (and autodoc then adds the annotated return type).
    """
    if not name.startswith("ilrl."):
        return
    for i, line in enumerate(lines):
        rtype = line[len(":rtype: ") :] if line.startswith(":rtype: ") else None
        if rtype is None or not re.search(r"\.(\s|$)|^(The|A|An) ", rtype):
            continue
        for j in range(i - 1, -1, -1):
            if lines[j].startswith(":returns: "):
                lines[j] = f":returns: {rtype}: {lines[j][len(':returns: ') :]}"
                del lines[i]
                return


def _is_table(obj) -> bool:
    try:
        from pydantic import BaseModel
    except ImportError:  # pragma: no cover
        return False
    return inspect.isclass(obj) and issubclass(obj, BaseModel)


def _skip_table_fields(app, what, name, obj, skip, options):
    """A settings table's keys are listed by :func:`_table_keys`, not as attributes."""
    # pydantic's own class attributes: ilrl's tables document their keys instead.
    if name in ("model_config", "model_fields", "model_computed_fields"):
        return True
    owner = getattr(app.env, "_ilrl_table", None)
    if owner is not None and name in owner.model_fields:
        return True
    return None


def _table_keys(app, what, name, obj, options, lines):
    """List a settings table's keys with their defaults and ranges."""
    if what != "class" or not _is_table(obj) or not name.startswith("ilrl."):
        app.env._ilrl_table = None
        return
    app.env._ilrl_table = obj
    from ilrl.tables import _bounds

    lines += ["", "**Keys**, each optional:", ""]
    for key, info in obj.model_fields.items():
        default = info.get_default()
        if _is_table(type(default)):
            sub = f"{type(default).__module__}.{type(default).__qualname__}"
            lines.append(f"- ``{key}``: the sub-table ``[{key}]`` (:class:`{sub}`)")
            continue
        shown = list(default) if isinstance(default, tuple) else default
        low, low_open, high, high_open = _bounds(info.metadata)
        rng = ""
        if low is not None or high is not None:
            left, right = "(" if low_open else "[", ")" if high_open else "]"
            lo = "" if low is None else f"{low:g}"
            hi = "" if high is None else f"{high:g}"
            rng = f", in {left}{lo}, {hi}{right}"
        what_ = f": {info.description}" if info.description else ""
        value = repr(shown).replace("'", '"') if not isinstance(shown, bool) else str(shown).lower()
        lines.append(f"- ``{key} = {value}``{rng}{what_}")
    lines.append("")


def _table_signature(app, what, name, obj, options, signature, return_annotation):
    """A settings table is built from its keys, listed below it: no signature."""
    if what == "class" and _is_table(obj):
        return "", None
    return None


def setup(app):
    app.connect("autodoc-process-signature", _table_signature)
    app.connect("autodoc-process-docstring", _table_keys, priority=300)
    app.connect("autodoc-skip-member", _skip_table_fields)
    # Before napoleon's own handler (priority 500).
    app.connect("autodoc-process-docstring", _no_inline_attribute_type, priority=400)
    # After napoleon's.
    app.connect("autodoc-process-docstring", _no_prose_return_type, priority=600)
    # After intersphinx's own handler (priority 500): only what it could not find.
    app.connect("missing-reference", _resolve_by_import, priority=900)
    app.connect("autodoc-process-bases", _skip_private_bases)

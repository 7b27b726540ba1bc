"""Write the small intersphinx inventories that the ilrl docs build reads offline.

The documentation links to torch, GPyTorch, BoTorch, Gymnasium, NumPy and the
Python standard library through :mod:`sphinx.ext.intersphinx`. The build must
never touch the network (CI has none), so ``docs/conf.py`` points intersphinx
at the ``*.inv`` files beside this script instead of the projects' own
``objects.inv``. Each file lists only the objects ilrl's pages and docstrings
refer to, with the URI that object has on the project's real site, relative to
the base URL in ``docs/conf.py`` -- which is where that project's own
``objects.inv`` lives, so a real inventory can replace one of these files
without any other change.

The files use the Sphinx inventory format, version 2: four plain header lines
(format, project, version, a note that the rest is zlib-compressed), then
zlib-compressed lines ``name domain:role priority uri dispname``. A ``uri``
ending in ``$`` stands for the name; a ``dispname`` of ``-`` means the name.

Run it after editing the tables below (the generated files are committed)::

    python docs/_inventories/make_inventories.py

The docs build is nitpicky, so a reference to an object missing here fails it
with ``reference target not found: <name>``: add the object to its project's
table at the URI its page has on the real site, and run this script.

To check a table against the project's real inventory, downloaded on a
machine with internet access::

    python docs/_inventories/make_inventories.py --verify torch path/to/objects.inv
"""

from __future__ import annotations

import argparse
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Project:
    """One intersphinx project: its real site and the objects ilrl links to."""

    name: str  # the intersphinx key in docs/conf.py, and the file stem
    title: str  # the project name in the inventory header
    version: str  # the version whose docs the URIs were checked against
    url: str  # the base URL (where the project's own objects.inv lives)
    objects: tuple[tuple[str, str, str], ...]  # (name, domain:role, relative uri)

    @property
    def path(self) -> Path:
        return HERE / f"{self.name}.inv"


def _objs(role: str, page: str, *names: str) -> tuple[tuple[str, str, str], ...]:
    """``names`` documented on one ``page``, each at the anchor of its full name."""
    return tuple((name, role, f"{page}#$") for name in names)


def _generated(role: str, *names: str) -> tuple[tuple[str, str, str], ...]:
    """``names`` that autosummary gives a page of their own: ``generated/<name>.html``."""
    return tuple((name, role, f"generated/{name}.html#$") for name in names)


PROJECTS = (
    Project(
        name="python",
        title="Python",
        version="3",
        url="https://docs.python.org/3/",
        objects=(
            *_objs("py:class", "library/functions.html", "int", "float", "bool", "object"),
            *_objs("py:class", "library/stdtypes.html", "str", "bytes", "list", "tuple", "dict"),
            ("None", "py:data", "library/constants.html#$"),
            *_objs("py:exception", "library/exceptions.html", "ValueError", "TypeError"),
            *_objs("py:exception", "library/exceptions.html", "KeyError", "RuntimeError"),
            *_objs("py:exception", "library/exceptions.html", "FileNotFoundError"),
            *_objs(
                "py:class",
                "library/collections.abc.html",
                "collections.abc.Callable",
                "collections.abc.Iterable",
                "collections.abc.Iterator",
                "collections.abc.Mapping",
                "collections.abc.Sequence",
            ),
            ("collections.Counter", "py:class", "library/collections.html#$"),
            ("enum.Enum", "py:class", "library/enum.html#$"),
            ("multiprocessing", "py:module", "library/multiprocessing.html#module-$"),
            ("os.PathLike", "py:class", "library/os.html#$"),
            ("os.replace", "py:function", "library/os.html#$"),
            ("argparse.ArgumentParser", "py:class", "library/argparse.html#$"),
            ("argparse.Namespace", "py:class", "library/argparse.html#$"),
            ("pathlib.Path", "py:class", "library/pathlib.html#$"),
            ("sqlite3", "py:module", "library/sqlite3.html#module-$"),
            ("sqlite3.Connection", "py:class", "library/sqlite3.html#$"),
            *_objs("py:data", "library/typing.html", "typing.Any", "typing.Literal"),
        ),
    ),
    Project(
        name="numpy",
        title="NumPy",
        version="2.4",
        url="https://numpy.org/doc/stable/",
        objects=(
            ("numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html#$"),
            ("numpy.percentile", "py:function", "reference/generated/numpy.percentile.html#$"),
            ("numpy.random.Generator", "py:class", "reference/random/generator.html#$"),
            ("numpy.random.default_rng", "py:function", "reference/random/generator.html#$"),
            (
                "numpy.random.SeedSequence",
                "py:class",
                "reference/random/bit_generators/generated/numpy.random.SeedSequence.html#$",
            ),
        ),
    ),
    Project(
        name="torch",
        title="PyTorch",
        version="2.13",
        url="https://docs.pytorch.org/docs/stable/",
        objects=(
            ("torch", "py:module", "torch.html#module-$"),
            ("torch.Tensor", "py:class", "tensors.html#$"),
            *_objs("py:class", "tensor_attributes.html", "torch.dtype", "torch.device"),
            ("torch.Size", "py:class", "size.html#$"),
            ("torch.autograd.Function", "py:class", "autograd.html#$"),
            *_generated("py:class", "torch.nn.Module", "torch.Generator", "torch.no_grad"),
            *_generated(
                "py:function",
                "torch.tensor",
                "torch.cat",
                "torch.rand",
                "torch.randint",
                "torch.manual_seed",
            ),
        ),
    ),
    Project(
        name="gpytorch",
        title="GPyTorch",
        version="1.15",
        url="https://docs.gpytorch.ai/en/stable/",
        objects=(
            *_objs(
                "py:class",
                "kernels.html",
                "gpytorch.kernels.Kernel",
                "gpytorch.kernels.RBFKernel",
                "gpytorch.kernels.ScaleKernel",
                "gpytorch.kernels.AdditiveKernel",
                "gpytorch.kernels.ProductKernel",
            ),
            ("gpytorch.constraints.Interval", "py:class", "constraints.html#$"),
            ("gpytorch.priors.Prior", "py:class", "priors.html#$"),
            ("gpytorch.models.ExactGP", "py:class", "models.html#$"),
            (
                "gpytorch.mlls.ExactMarginalLogLikelihood",
                "py:class",
                "marginal_log_likelihoods.html#$",
            ),
            ("gpytorch.distributions.MultivariateNormal", "py:class", "distributions.html#$"),
        ),
    ),
    Project(
        name="botorch",
        title="BoTorch",
        version="0.18",
        url="https://botorch.readthedocs.io/en/stable/",
        objects=(
            ("botorch.models.model.Model", "py:class", "models.html#$"),
            ("botorch.models.gp_regression.SingleTaskGP", "py:class", "models.html#$"),
            ("botorch.posteriors.posterior.Posterior", "py:class", "posteriors.html#$"),
            *_objs(
                "py:class",
                "acquisition.html",
                "botorch.acquisition.acquisition.AcquisitionFunction",
                "botorch.acquisition.analytic.AnalyticAcquisitionFunction",
                "botorch.acquisition.analytic.ExpectedImprovement",
                "botorch.acquisition.analytic.LogExpectedImprovement",
            ),
            ("botorch.fit.fit_gpytorch_mll", "py:function", "fit.html#$"),
            ("botorch.optim.optimize.optimize_acqf_discrete", "py:function", "optim.html#$"),
        ),
    ),
    Project(
        name="gymnasium",
        title="Gymnasium",
        version="1.4",
        url="https://gymnasium.farama.org/",
        objects=(
            ("gymnasium.Env", "py:class", "api/env/#$"),
            *_objs("py:method", "api/env/", "gymnasium.Env.reset", "gymnasium.Env.step"),
            *_objs("py:function", "api/registry/", "gymnasium.make", "gymnasium.register"),
            *_objs(
                "py:class",
                "api/spaces/fundamental/",
                "gymnasium.spaces.Box",
                "gymnasium.spaces.Discrete",
                "gymnasium.spaces.MultiDiscrete",
            ),
        ),
    ),
    Project(
        name="hmmlearn",
        title="hmmlearn",
        version="0.3",
        url="https://hmmlearn.readthedocs.io/en/stable/",
        objects=(("hmmlearn.hmm.GaussianHMM", "py:class", "api.html#$"),),
    ),
    Project(
        name="matplotlib",
        title="Matplotlib",
        version="3.10",
        url="https://matplotlib.org/stable/",
        objects=(
            ("matplotlib.axes.Axes", "py:class", "api/_as_gen/matplotlib.axes.Axes.html#$"),
            ("matplotlib.figure.Figure", "py:class", "api/_as_gen/matplotlib.figure.Figure.html#$"),
            (
                "matplotlib.pyplot.subplots",
                "py:function",
                "api/_as_gen/matplotlib.pyplot.subplots.html#$",
            ),
            ("matplotlib.pyplot.show", "py:function", "api/_as_gen/matplotlib.pyplot.show.html#$"),
        ),
    ),
)

# Sphinx's Python domain gives modules priority 0 and other objects 1.
_PRIORITY = {"py:module": 0}


def render(project: Project) -> bytes:
    """The bytes of ``project``'s inventory (deterministic: sorted, fixed zlib level)."""
    header = (
        "# Sphinx inventory version 2\n"
        f"# Project: {project.title}\n"
        f"# Version: {project.version}\n"
        "# The remainder of this file is compressed using zlib.\n"
    )
    names = [name for name, _, _ in project.objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"{project.name}: listed twice: {duplicates}")
    lines = []
    for name, role, uri in sorted(project.objects):
        if " " in name or role.count(":") != 1 or uri.startswith(("/", "http")):
            raise ValueError(f"{project.name}: bad entry {(name, role, uri)}")
        lines.append(f"{name} {role} {_PRIORITY.get(role, 1)} {uri} -\n")
    return header.encode() + zlib.compress("".join(lines).encode(), 9)


def write_all() -> list[Path]:
    """Write every project's inventory; return the paths that changed."""
    changed = []
    for project in PROJECTS:
        data = render(project)
        if not project.path.exists() or project.path.read_bytes() != data:
            project.path.write_bytes(data)
            changed.append(project.path)
    return changed


def verify(name: str, real_inventory: Path) -> int:
    """Compare one project's table with its real ``objects.inv``; print mismatches."""
    from sphinx.util.inventory import InventoryFile

    project = next(p for p in PROJECTS if p.name == name)
    real = InventoryFile.loads(real_inventory.read_bytes(), uri="").data
    problems = 0
    for obj, role, uri in project.objects:
        expected = uri[:-1] + obj if uri.endswith("$") else uri
        item = real.get(role, {}).get(obj)
        if item is None:
            print(f"missing: {obj} ({role})")
            problems += 1
        elif item.uri != expected:
            print(f"moved:   {obj}: {expected} -> {item.uri}")
            problems += 1
    print(f"{name}: {len(project.objects)} objects, {problems} problems")
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--verify",
        nargs=2,
        metavar=("PROJECT", "OBJECTS_INV"),
        help="compare PROJECT's table with a real objects.inv instead of writing",
    )
    args = parser.parse_args(argv)
    if args.verify:
        return verify(args.verify[0], Path(args.verify[1]))
    for path in write_all():
        print(f"wrote {path.relative_to(HERE.parent.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

from __future__ import annotations

import ast
import importlib.util
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ilrl

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
INVENTORIES = DOCS / "_inventories"
TUTORIALS = sorted((DOCS / "tutorials").glob("plot_*.py"))

# Refuses and logs every internet connection of the process, so that a test sees
# an attempt even where the code under test would swallow the error.
NO_NETWORK = """
import socket, sys
log = open(sys.argv.pop(1), "a")
def refuse(what):
    def blocked(*args, **kwargs):
        log.write(f"{what} {args!r}\\n"); log.flush()
        raise OSError("network access during the docs build")
    return blocked
real_connect = socket.socket.connect
def connect(self, address):
    if self.family in (socket.AF_INET, socket.AF_INET6):
        return refuse("connect")(address)
    return real_connect(self, address)
socket.socket.connect = connect
socket.getaddrinfo = refuse("getaddrinfo")
socket.create_connection = refuse("create_connection")
"""
NO_NETWORK_SPHINX = NO_NETWORK + "from sphinx.cmd.build import main\nsys.exit(main(sys.argv[1:]))\n"


def public_modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(ilrl.__path__, prefix="ilrl."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        if info.ispkg:
            continue  # packages re-export their modules, which are documented themselves
        names.append(info.name)
    return sorted(names)


def test_every_public_module_is_in_the_api_reference():
    api = (DOCS / "api.rst").read_text()
    missing = [m for m in public_modules() if f"automodule:: {m}\n" not in api]
    assert not missing, f"add these modules to docs/api.rst: {missing}"


def _intersphinx_mapping() -> dict[str, tuple[str, str]]:
    """``intersphinx_mapping`` from docs/conf.py, read without running conf.py."""
    for node in ast.parse((DOCS / "conf.py").read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "intersphinx_mapping" for t in node.targets
        ):
            return ast.literal_eval(node.value)
    raise AssertionError("docs/conf.py sets no intersphinx_mapping")


def _make_inventories():
    spec = importlib.util.spec_from_file_location(
        "make_inventories", INVENTORIES / "make_inventories.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_intersphinx_uses_local_inventories_only():
    mapping = _intersphinx_mapping()
    assert set(mapping) >= {"python", "numpy", "torch", "gpytorch", "botorch", "gymnasium"}
    for name, (url, inventory) in mapping.items():
        assert url.startswith("https://") and url.endswith("/"), (name, url)
        assert isinstance(inventory, str) and "://" not in inventory, (name, inventory)
        assert (DOCS / inventory).is_file(), f"{name}: {inventory} is missing"


def test_inventories_are_generated_and_load():
    pytest.importorskip("sphinx", exc_type=ModuleNotFoundError)
    from sphinx.util.inventory import InventoryFile

    make = _make_inventories()
    mapping = _intersphinx_mapping()
    for project in make.PROJECTS:
        url, inventory = mapping[project.name]
        assert url == project.url, f"{project.name}: conf.py and make_inventories.py disagree"
        data = (DOCS / inventory).read_bytes()
        assert data == make.render(project), (
            f"{inventory} is stale: run python docs/_inventories/make_inventories.py"
        )
        loaded = InventoryFile.loads(data, uri=url).data
        for obj, role, uri in project.objects:
            item = loaded[role][obj]
            assert item.uri == url + (uri[:-1] + obj if uri.endswith("$") else uri)
            assert item.project_name == project.title


def test_the_network_guard_catches_a_download(tmp_path):
    log = tmp_path / "network.log"
    attempt = "import urllib.request\nurllib.request.urlopen('https://botorch.org/', timeout=5)\n"
    result = subprocess.run(
        [sys.executable, "-c", NO_NETWORK + attempt, str(log)], capture_output=True, text=True
    )
    assert result.returncode != 0
    assert "network access during the docs build" in result.stderr
    assert log.read_text().strip(), "the attempt was not logged"


# ------------------------------------------------ no internal brief cited
# Users never see the internal brief the method was first written up in: the
# docs and docstrings cite the paper's equations and the docs' page "The
# method" (docs/method.md).
# What the docs build generates, and binary files.
_NOT_SOURCES = ("docs/_build/", "docs/auto_tutorials/", "docs/sg_execution_times.rst")
_TEXT_SUFFIXES = {".py", ".md", ".rst", ".txt", ".toml", ".cfg", ".json", ".csv", ".html"}


def _source_files() -> list[str]:
    files = []
    for top in ("src", "docs"):
        for path in sorted((ROOT / top).rglob("*")):
            name = path.relative_to(ROOT).as_posix()
            if path.is_file() and path.suffix in _TEXT_SUFFIXES and "__pycache__" not in name:
                if not name.startswith(_NOT_SOURCES):
                    files.append(name)
    return files


def test_the_source_list_covers_src_and_docs():
    files = _source_files()
    assert "docs/method.md" in files and "src/ilrl/actions.py" in files


@pytest.mark.parametrize("name", _source_files())
def test_no_reference_to_the_internal_brief(name):
    lines = (ROOT / name).read_text(encoding="utf-8").splitlines()
    hits = [f"{name}:{i}: {line.strip()}" for i, line in enumerate(lines, 1) if "SPEC" in line]
    assert not hits, (
        "cite the paper's equation or a section of docs/method.md instead:\n" + "\n".join(hits)
    )


# ------------------------------------------------------------ the built docs
@pytest.fixture(scope="module")
def built_docs(tmp_path_factory) -> tuple[Path, str]:
    """The HTML docs, built once for this module as CI builds them, and the network log."""
    pytest.importorskip("sphinx", exc_type=ModuleNotFoundError)
    tmp_path = tmp_path_factory.mktemp("docs")
    network_log = tmp_path / "network.log"
    network_log.touch()
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            NO_NETWORK_SPHINX,
            str(network_log),
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            str(DOCS),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return tmp_path / "html", network_log.read_text()


@pytest.mark.slow
def test_docs_build_without_warnings_or_network(built_docs):
    html, network_log = built_docs
    assert network_log == "", "the docs build tried to reach the network"
    api = (html / "api.html").read_text()
    # Types in signatures and docstrings link to the projects' real sites.
    for link in (
        "https://botorch.readthedocs.io/en/stable/models.html#botorch.models.model.Model",
        "https://docs.gpytorch.ai/en/stable/kernels.html#gpytorch.kernels.Kernel",
        "https://docs.pytorch.org/docs/stable/tensors.html#torch.Tensor",
        "https://numpy.org/doc/stable/reference/generated/numpy.ndarray.html#numpy.ndarray",
        "https://docs.python.org/3/library/pathlib.html#pathlib.Path",
    ):
        assert f'href="{link}"' in api, f"no link to {link}"
    # A private base class is replaced by its public bases.
    assert "_ReferenceValueAcquisition" not in api


# Calls that put a figure on a tutorial's page: pyplot's own, and
# ilrl.plotting.show for figures drawn without pyplot (one per argument).
_PYPLOT_FIGURES = {"subplots", "figure", "subplot_mosaic"}


def _figures_drawn(tutorial: Path) -> int:
    """How many figures ``tutorial`` draws, counted from its code (loops aside)."""
    count = 0
    for node in ast.walk(ast.parse(tutorial.read_text())):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Attribute) and func.attr in _PYPLOT_FIGURES:
            if isinstance(func.value, ast.Name) and func.value.id == "plt":
                count += 1
        elif isinstance(func, ast.Name) and func.id == "show":
            count += len(node.args)
    return count


def _gallery_images(page: Path) -> list[str]:
    """The ``src`` of every image sphinx-gallery scraped onto ``page``."""
    return re.findall(
        r'<img[^>]*src="([^"]*sphx_glr_[^"]*)"[^>]*class\s*=\s*"sphx-glr-(?:single|multi)-img',
        page.read_text(),
    )


def test_the_figure_count_sees_the_tutorials_figures():
    counts = {t.stem: _figures_drawn(t) for t in TUTORIALS}
    # 01 and 02: plt.subplots; 03: the demonstration plus Figs. 2, 5 and 6.
    assert counts["plot_01_sequence_gps"] == 1
    assert counts["plot_02_safe_exploration"] == 1
    assert counts["plot_03_teaching_the_robot"] == 4
    assert counts["plot_04_being_the_teacher"] == 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "tutorial", [t for t in TUTORIALS if _figures_drawn(t)], ids=lambda t: t.stem
)
def test_every_figure_of_a_tutorial_is_on_its_page(built_docs, tutorial):
    html, _ = built_docs
    page = html / "auto_tutorials" / f"{tutorial.stem}.html"
    images = _gallery_images(page)
    assert len(images) >= _figures_drawn(tutorial), (
        f"{page.name} shows {len(images)} of the {_figures_drawn(tutorial)} figures its code "
        "draws: a figure built without pyplot needs ilrl.plotting.show"
    )
    for src in images:
        assert (page.parent / src).resolve().is_file(), src


@pytest.mark.slow
def test_the_gallery_lists_the_tutorials_in_order(built_docs):
    html, _ = built_docs
    index = (html / "auto_tutorials" / "index.html").read_text()
    listed = list(dict.fromkeys(re.findall(r'href="(plot_\d\d_\w+)\.html"', index)))
    assert listed == [t.stem for t in TUTORIALS]

from __future__ import annotations

import ast
import importlib.util
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import ilrl

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
INVENTORIES = DOCS / "_inventories"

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


@pytest.mark.slow
def test_docs_build_without_warnings_or_network(tmp_path):
    pytest.importorskip("sphinx", exc_type=ModuleNotFoundError)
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
    assert network_log.read_text() == "", "the docs build tried to reach the network"
    api = (tmp_path / "html" / "api.html").read_text()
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

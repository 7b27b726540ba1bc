"""``--host`` beyond this machine needs ``--public`` (issue 29): an unset ``$HOST`` exposes nothing.

``--host ''`` (what ``--host "$HOST"`` gives when ``HOST`` is unset) and
``--host 0.0.0.0`` listen on every interface; without ``--public`` the run
is refused in one line that names the fix, before anything is created, and
with it a warning says what it means. A loopback host needs nothing.
"""

from __future__ import annotations

import argparse
import socket
from pathlib import Path

import pytest

from ilrl.cli import _resume_command, main

WEB = ["run", "single-box", "--teacher", "web", "--quiet", "--no-figures"]


@pytest.mark.parametrize(
    ("host", "where"),
    [
        ("", "every network interface"),
        ("0.0.0.0", "every network interface"),
        ("::", "every network interface"),
        ("192.168.1.5", "'192.168.1.5'"),
        ("robot-pc", "'robot-pc'"),
    ],
)
def test_a_host_others_reach_is_refused_without_public(tmp_path: Path, capsys, host, where):
    assert main([*WEB, "--host", host, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ilrl run: error: --host ")
    assert f"reachable on {where}" in err and "add --public if you mean it" in err
    assert "leave --host out (127.0.0.1)" in err
    assert not (tmp_path / "r").exists()


def test_public_is_for_the_web_teacher(tmp_path: Path, capsys):
    assert main(["run", "single-box", "--public", "--out", str(tmp_path / "r")]) == 2
    assert "--public is for --teacher web" in capsys.readouterr().err


def taken_port(host: str) -> socket.socket:
    taken = socket.socket()
    taken.bind((host, 0))
    taken.listen(1)
    return taken


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "localhost"])
def test_a_loopback_host_needs_no_public(tmp_path: Path, capsys, host):
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    # A port in use ends the run as soon as the console tries to listen: past the check.
    with taken_port("127.0.0.1" if host == "localhost" else host) as taken:
        port = str(taken.getsockname()[1])
        rc = main([*WEB, "--host", host, "--port", port, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot listen on" in err and "--public" not in err, err


def test_with_public_it_warns_and_listens_everywhere(tmp_path: Path, capsys):
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
    with taken_port("0.0.0.0") as taken:
        port = str(taken.getsockname()[1])
        argv = [*WEB, "--host", "0.0.0.0", "--public", "--port", port]
        rc = main([*argv, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert err.startswith(
        "ilrl run: warning: --public: the teaching console listens on every network interface"
    )
    assert "plain HTTP" in err
    assert rc == 2 and f"cannot listen on 0.0.0.0:{port}" in err


def test_a_wildcard_hosts_url_names_this_machine():
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    from ilrl.web.server import ConsoleServer

    server = ConsoleServer(None, host="", port=0)
    try:
        assert server.url.startswith(f"http://{socket.gethostname()}:{server.port}/?token=")
    finally:
        server.stop()


def test_the_resume_command_keeps_public():
    args = argparse.Namespace(
        experiment="single-box",
        seed=0,
        teacher="web",
        host="0.0.0.0",
        port=0,
        public=True,
        learner="ilrl",
    )
    command = _resume_command(args, Path("runs/x"), 5)
    assert command.endswith("--teacher web --host 0.0.0.0 --port 0 --public")

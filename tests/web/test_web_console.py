"""The teaching console in a real browser, driving a real ``ilrl run --teacher web``.

Five single-box episodes are taught through the page: a bad sequence and a
file that is no trajectory refused (nothing changes), a built
demonstration, a proposal previewed and approved, one rejected and followed
by a typed demonstration with a step that does nothing (confirmed), a
second tab's answer to an answered question refused, and a reload in the
middle. The store is then checked against what was clicked. A second test
kills the server while a question is pending and resumes it at the same URL,
where the page left open reconnects by itself. A third types
demonstrations that collide, fail or have an idle step, on a 1366x768 window:
each gets a confirmation next to Submit that names what will happen, nothing
is stored until it is confirmed, and typos get their message next to the
button pressed, steps counted from 1; its progress bar shows no ETA.
"""

from __future__ import annotations

import io
import json
import re
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ilrl.store import ExperienceStore

pytestmark = pytest.mark.slow

BUILT = "grasp:start_0 displace:target_0 retract:rest"
#: A typed demonstration whose first step does nothing: the hand is already at rest.
TYPED = "retract:rest grasp:start_0 displace:target_0 retract:rest"
WAIT = 30_000  # ms: an episode's simulation and animation take a few seconds


def get(url: str, token: str | None = None) -> tuple[int, str]:
    request = urllib.request.Request(url, headers={"X-Token": token} if token else {})
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def post(url: str, body: dict, token: str | None) -> tuple[int, dict]:
    data = json.dumps(body).encode()
    headers = {"Content-Type": "application/json", **({"X-Token": token} if token else {})}
    request = urllib.request.Request(url, data=data, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read() or b"{}")


def next_question(page, previous: str | None) -> dict | None:
    """Wait for a question other than ``previous`` and return it (``None``: the run is over)."""
    page.wait_for_function(
        "(prev) => state && ((state.status === 'question' && state.question.id !== prev)"
        " || state.status === 'finished')",
        arg=previous,
        timeout=WAIT,
    )
    return page.evaluate("state.status === 'question' ? state.question : null")


def committed(page, episode: int) -> None:
    page.get_by_text(re.compile(rf"^Episode {episode}: ")).wait_for(timeout=WAIT)


def says(page, text: str) -> str:
    """Wait until the page's message shows ``text``; the message."""
    from playwright.sync_api import expect

    message = page.get_by_role("alert")
    expect(message).to_contain_text(text, timeout=WAIT)
    return message.inner_text()


def asks_to_confirm(page, text: str) -> str:
    """Wait until the confirmation next to Submit names ``text``; its text."""
    from playwright.sync_api import expect

    box = page.get_by_role("alertdialog")
    expect(box).to_contain_text(text, timeout=WAIT)
    return box.inner_text()


def stored_count(out: Path) -> int:
    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        return len(store)


def test_token_is_required(web_run):
    run = web_run(1)
    assert get(run.base + "/")[0] == 403
    assert get(run.base + "/api/state")[0] == 403
    assert get(run.base + "/api/state?token=wrong")[0] == 403
    assert get(run.base + "/api/state", token=run.token[:-1])[0] == 403
    status, body = post(run.base + "/api/judge", {"question": "q1", "approve": True}, None)
    assert status == 403 and "token" in body["error"]
    status, text = get(run.url)
    assert status == 200 and "ilrl teaching console" in text
    status, text = get(run.base + "/api/state?since=-1", token=run.token)
    assert status == 200
    state = json.loads(text)
    while state["status"] != "question":  # long polling: each answer is the next change
        status, text = get(run.base + f"/api/state?since={state['version']}", token=run.token)
        state = json.loads(text)
    assert state["question"]["episode"] == 1
    assert run.url.startswith("http://127.0.0.1:")  # the default binds this machine only


def test_five_episodes_taught_through_the_page(web_run, browser, tmp_path, shoot):
    out = tmp_path / "run"
    run = web_run(5)
    context = browser.new_context(viewport={"width": 1280, "height": 1000})
    page = context.new_page()
    page.goto(run.url)

    # Episode 1: the learner knows nothing and asks for a demonstration.
    q = next_question(page, None)
    assert q["kind"] == "demonstrate" and q["episode"] == 1
    scene = page.get_by_role("img", name=re.compile("^Scene"))
    scene.wait_for()
    assert page.evaluate("document.getElementById('scene-img').naturalWidth") > 0
    assert page.locator("#scene").get_by_text("start_0", exact=True).is_visible()  # labelled
    assert "has not succeeded at anything yet" in page.locator("#why").inner_text()
    assert not page.locator("#why-numbers").is_visible()  # a demonstration has no numbers
    shoot(page, "console-demonstrate")

    # Bad input gets a message and changes nothing.
    field = page.get_by_label("Demonstration")
    submit = page.get_by_role("button", name="Submit demonstration")
    for typed, message in [
        ("jump:start_0", "unknown primitive 'jump'"),
        ("grasp:moon", "unknown reference point 'moon'"),
        ("", "empty sequence"),
    ]:
        field.fill(typed)
        submit.click()
        says(page, message)
    page.set_input_files(
        "#file", files=[{"name": "notes.npz", "mimeType": "application/zip", "buffer": b"hi"}]
    )
    page.get_by_role("button", name="Submit trajectory file").click()
    page.get_by_text(re.compile("notes.npz is no usable trajectory")).wait_for(timeout=WAIT)
    assert page.evaluate("state.question.id") == q["id"]
    assert stored_count(out) == 0

    # A built demonstration: primitive, then reference point, step by step.
    for primitive, reference in [
        ("grasp", "start_0"),
        ("displace", "target_0"),
        ("retract", "rest"),
    ]:
        page.get_by_label("Primitive").select_option(primitive)
        page.get_by_label("Reference point").select_option(reference)
        page.get_by_role("button", name="Add step").click()
    assert field.input_value() == BUILT
    submit.click()
    committed(page, 1)
    last = page.locator("#last-outcome").inner_text()
    assert last.startswith("success"), last
    page.get_by_role("img", name=re.compile("^Animation of episode 1")).wait_for(timeout=WAIT)

    # The next questions: reject the first proposal and demonstrate by typing,
    # approve the second (after a preview); a reload and a stale second tab in
    # between. (After one approval the learner acts alone, so the rejection comes
    # first.)
    approved = rejected = None
    reloaded = second_tab = False
    previous = q["id"]
    episode = 1
    while True:
        q = next_question(page, previous)
        if q is None:
            break
        previous = q["id"]
        episode = q["episode"]
        if q["kind"] == "propose" and rejected is None:
            proposal = q["proposal"]["sequence"]
            # The reason in words; the numbers behind it on demand.
            assert "eq. (4)" not in page.locator("#why").inner_text()
            assert not page.locator("#why-details").is_visible()
            page.get_by_text("The numbers behind it").click()
            numbers = page.locator("#why-details").inner_text()
            assert numbers == q["details"] and f"θ = {q['theta']:g}" in numbers
            assert f"outcome model of {proposal} in this class" in numbers
            page.get_by_role("button", name="Reject").click()
            q = next_question(page, previous)
            previous = q["id"]
            assert q["kind"] == "demonstrate" and q["cause"] == "rejected"
            assert q["rejected"] == proposal and q["episode"] == episode
            assert "you rejected" in page.locator("#why").inner_text()
            field.fill(TYPED)
            submit.click()
            asks_to_confirm(page, "Step 1 retract:rest does nothing")
            assert page.locator("#dry-steps li.idle").count() == 1
            page.get_by_role("button", name="Submit anyway").click()
            rejected = (episode, proposal, TYPED)
            committed(page, episode)
        elif q["kind"] == "propose" and approved is None:
            assert page.locator("#proposal-steps li").count() == len(q["proposal"]["steps"])
            page.get_by_role("button", name="Preview").click()
            page.get_by_role("img", name=re.compile("^Preview of ")).wait_for(timeout=WAIT)
            assert "Outcome:" in page.locator("#preview-outcome").inner_text()
            shoot(page, "console-proposal")
            stale = context.new_page()
            stale.goto(run.url)
            next_question(stale, None)
            # This tab has not seen the answer yet: it shows no news from now on.
            stale.evaluate("render = () => {}")
            page.get_by_role("button", name="Approve").click()
            approved = (episode, q["proposal"]["sequence"])
            committed(page, episode)
            stale.get_by_role("button", name="Approve").click()
            assert "approved" in says(stale, "already answered")
            second_tab = True
            stale.close()
        elif q["kind"] == "propose":
            page.get_by_role("button", name="Approve").click()
            committed(page, episode)
        else:
            field.fill(BUILT)
            submit.click()
            committed(page, episode)
        if not reloaded:
            page.reload()
            reloaded = True
    assert run.wait() == 0, "".join(run.stderr)
    page.get_by_text("The run is over").wait_for(timeout=WAIT)
    shoot(page, "console-finished")
    context.close()
    assert approved and rejected and second_tab and reloaded

    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        eps = {e.episode: e for e in store.episodes()}
        demos = dict(store.demonstrations())
    assert sorted(eps) == [1, 2, 3, 4, 5]
    assert eps[1].decision == "demonstrate" and str(eps[1].executed) == BUILT
    n, sequence = approved
    assert eps[n].approved is True and str(eps[n].executed) == sequence
    n, proposal, typed = rejected
    assert eps[n].approved is False and str(eps[n].proposal) == proposal
    # What is executed is what the teacher typed, the idle first step included.
    assert str(eps[n].executed) == typed and str(demos[n].intended) == typed


def recorded_demonstration(path: Path) -> Path:
    """A scripted teacher's recorded trajectory for episode 1 of the run (seed 0), as a file."""
    from ilrl.demonstrations import save_demonstration
    from ilrl.experiments.config import default_config
    from ilrl.experiments.run import make_env
    from ilrl.seeding import int_seed
    from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher

    env = make_env(default_config("single-box"))
    env.reset(seed=int_seed(0, 1, "env"))
    demo = ScriptedTeacher(PrimitiveLibrary.default(), seed=0, prefer_lift=True).demonstrate(env)
    env.close()
    assert str(demo.intended) == BUILT
    return save_demonstration(path, demo)


def test_a_killed_console_resumes_with_the_pending_question(web_run, browser, tmp_path):
    out = tmp_path / "run"
    run = web_run(2)
    page = browser.new_page()
    page.goto(run.url)
    first = next_question(page, None)
    # A recorded trajectory that the teacher says shows something else: they choose.
    said = "grasp:start_0 displace:target_0 retract:rest retract:rest"
    page.get_by_label("Demonstration").fill(said)
    page.set_input_files("#file", recorded_demonstration(tmp_path / "shown.npz"))
    page.get_by_role("button", name="Submit trajectory file").click()
    says(page, "differs from what you said")
    assert (
        f"reads the trajectory as {BUILT}, but you said it shows {said}"
        in page.locator("#mismatch-text").inner_text()
    )
    assert stored_count(out) == 0
    page.get_by_role("button", name="Execute what I said").click()
    # What it said ends in a step that does nothing: confirmed like a typed sequence.
    asks_to_confirm(page, "Step 4 retract:rest does nothing")
    chosen = page.get_by_role("button", name="Execute what I said")
    assert 0 <= gap(page, page.get_by_role("alertdialog"), chosen) < 40
    assert stored_count(out) == 0
    page.get_by_role("button", name="Submit anyway").click()
    committed(page, 1)
    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        assert str(store.episode(1).executed) == said
    pending = next_question(page, first["id"])
    run.kill()  # SIGKILL: nothing runs after it
    assert stored_count(out) == 1

    resumed = web_run(2, "--resume", out=out)  # --port 0, as the first run
    # The same URL (the port and token kept in the run's console.json), so the
    # page left open reconnects by itself: no reload, no new address to copy.
    assert resumed.url == run.url
    again = next_question(page, pending["id"])
    assert again["episode"] == pending["episode"] == 2
    assert again["kind"] == pending["kind"]
    assert again.get("proposal") == pending.get("proposal")
    assert page.locator("#counts").inner_text().startswith("1")  # the committed episode counts
    if again["kind"] == "propose":
        page.get_by_role("button", name="Approve").click()
    else:
        page.get_by_label("Demonstration").fill(BUILT)
        page.get_by_role("button", name="Submit demonstration").click()
    assert resumed.wait() == 0, "".join(resumed.stderr)
    assert stored_count(out) == 2
    page.close()


#: Typed demonstrations of episode 1 (seed 0) that need a confirmation, and what it names.
COLLIDES = "grasp:start_0 push:target_0 retract:rest"
RISKY = [
    (COLLIDES, ["Step 2 push:target_0 hits the obstacle", "step 3 will not run"]),
    ("grasp:start_0 displace:store_a_0 retract:rest", ["The task will not be solved: failed:"]),
    (TYPED, ["Step 1 retract:rest does nothing"]),
]


def gap(page, below, above) -> float:
    """Pixels from the bottom of ``above`` to the top of ``below``, both inside the viewport."""
    a, b = above.bounding_box(), below.bounding_box()
    height = page.viewport_size["height"]
    assert 0 <= a["y"] and b["y"] + b["height"] <= height + 1, "out of view"  # + sub-pixels
    return b["y"] - (a["y"] + a["height"])


def test_typed_demonstrations_are_confirmed_and_refused_where_the_eye_is(
    web_run, browser, tmp_path, shoot
):
    out = tmp_path / "run"
    run = web_run(1, quiet=False)  # with its progress bar
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    page.goto(run.url)
    q = next_question(page, None)
    field = page.get_by_label("Demonstration")
    submit = page.get_by_role("button", name="Submit demonstration")
    message = page.get_by_role("alert")

    # At 100 % zoom the field draws the underscore: start_0 does not read "start 0".
    shots = []
    for text in ["start_0", "start 0"]:
        field.fill(text)
        shots.append(np.asarray(Image.open(io.BytesIO(field.screenshot())).convert("L")))
    assert (np.abs(shots[0].astype(int) - shots[1]) > 40).sum() >= 5

    # Errors: next to the button pressed, steps counted from 1, the task's own example.
    for typed, text in [
        ("grasp:start_0 jump:start_0", "step 2 (jump:start_0) has unknown primitive 'jump'"),
        ("grasp:start_0 grasp:moon", "step 2 (grasp:moon) has unknown reference point 'moon'"),
        (
            "grasp:start_0 grasp",
            "step 2 (grasp) is malformed: write a step as primitive:reference, e.g. grasp:start_0",
        ),
    ]:
        field.fill(typed)
        submit.click()
        assert "open:door" not in says(page, text)
        assert 0 <= gap(page, message, submit) < 40
        assert field.get_attribute("aria-invalid") == "true"
    field.fill(COLLIDES)
    assert field.get_attribute("aria-invalid") == "false"  # an edit clears the mark
    upload = page.get_by_role("button", name="Submit trajectory file")
    upload.click()
    says(page, "Choose a trajectory file first")
    assert 0 <= gap(page, message, upload) < 40

    # Check names the risk too; Submit asks, next to itself, and runs nothing.
    page.get_by_role("button", name="Check").click()
    says(page, "Submit will ask you to confirm: Step 2 push:target_0 hits the obstacle")
    box = page.get_by_role("alertdialog")
    for typed, names in RISKY:
        field.fill(typed)
        assert box.is_hidden()  # a changed sequence is not the one confirmed
        submit.click()
        for name in names:
            asks_to_confirm(page, name)
        assert 0 <= gap(page, box, submit) < 40
        assert stored_count(out) == 0 and page.evaluate("state.question.id") == q["id"]
    assert page.locator("#dry-steps li.idle").count() == 1
    page.keyboard.press("Enter")  # the focus is on Change it: a stray Enter runs nothing
    assert box.is_hidden() and stored_count(out) == 0

    # Only the page's confirmation of this very sequence executes it.
    for confirm in [None, True, TYPED]:
        status, reply = post(
            run.base + "/api/demonstrate",
            {"question": q["id"], "sequence": COLLIDES, "confirm": confirm},
            run.token,
        )
        assert status == 200 and reply["needs_confirmation"] and reply["confirm"] == COLLIDES
    assert stored_count(out) == 0
    field.fill(COLLIDES)
    submit.click()
    asks_to_confirm(page, "Step 2 push:target_0 hits the obstacle")
    assert page.locator("#dry-steps li.stops").count() == 1
    shoot(page, "console-confirm")
    # The counts figure is shown at its own size: its 9.5-pt fonts are not scaled down.
    shown, natural = page.evaluate("[figure.clientWidth, figure.naturalWidth]")
    assert shown >= 0.95 * natural, (shown, natural)
    page.get_by_role("button", name=re.compile("^Submit anyway")).click()
    committed(page, 1)
    says(page, f"Demonstration taken: {COLLIDES}")  # in view once the question's card closes
    # Its replay: large enough to see, with the outcome's caption wrapped, not cut.
    gif = page.get_by_role("img", name=re.compile("^Animation of episode 1"))
    gif.wait_for(timeout=WAIT)
    page.wait_for_function("document.getElementById('last-img').naturalWidth > 0", timeout=WAIT)
    size = page.evaluate(
        "[document.getElementById('last-img').naturalWidth,"
        " document.getElementById('last-img').naturalHeight]"
    )
    assert size[0] >= 400 and size[1] >= 300 + 40, size
    assert run.wait() == 0, "".join(run.stderr)
    # The bar counts, but a person's pace makes no ETA (tqdm's "<00:00" left, its "s/ep").
    bar = "".join(run.stderr)
    assert "1/1" in bar and not re.search(r"<\d|s/ep|ep/s", bar), bar
    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        episode = store.episode(1)
    assert str(episode.executed) == COLLIDES and episode.collision
    page.close()

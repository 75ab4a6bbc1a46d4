"""The studio (orthosis studio) in a real headless browser: Debian's chromium through Playwright.

One studio serves the bundled arm (its mesh as a scan, so the missing stages the studio runs
itself take seconds, not the photo reconstruction's minutes) from a temporary folder.  In
chromium: the page loads, the design is drawn; a cut height typed in changes the geometry on
the page (the design's digest and the canvas pixels); Save writes a config; Print offers
orthosis.3mf for download.  Then the workflow (Snakemake) rebuilds from the saved config the
same design.json, crease pattern and 3MF, byte for byte.  Bad edits leave a message on the page
and a server that still answers.  The crop's base plane dragged with the mouse (its handle,
found on the canvas from the camera the test sets) moves the crop by the distance dragged.  The
page requests nothing outside 127.0.0.1.

Skips when chromium is missing (``bash scripts/install_chromium.sh``) or playwright is not
installed (``make setup``).  Playwright's own browsers are never downloaded: it drives the
system chromium (executable_path).
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest
import yaml

from conftest import DATA, REPO, env_with_venv

CASE = "studio_arm"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--no-first-run"]


def _chromium() -> str:
    for cand in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")):
        if cand and Path(cand).is_file():
            return cand
    pytest.skip("chromium not found (install it with `bash scripts/install_chromium.sh`, or set $CHROMIUM)")


# -- without a browser ---------------------------------------------------------------------------
def test_numbers_and_orientation_helpers():
    from pipeline.errors import InputError
    from studio.app import margin_colors, normal_to_wxyz, parse_numbers, wxyz_to_normal

    assert parse_numbers("30, 60;90 120", "design.heights_mm") == (30.0, 60.0, 90.0, 120.0)
    with pytest.raises(InputError, match=r"design.heights_mm: '30, x' is not accepted; expected numbers"):
        parse_numbers("30, x", "design.heights_mm")
    for n in ([0, 0, 1], [0, 0, -1], [0.982, 0.0, 0.19], [0.3, -0.4, 0.866]):
        u = np.asarray(n) / np.linalg.norm(n)
        assert np.allclose(wxyz_to_normal(normal_to_wxyz(u)), u, atol=1e-12)
    c = margin_colors(np.array([-1.0, 0.0, 0.5, 1.0]))
    assert c.tolist() == [[130, 30, 160], [215, 40, 40], [240, 200, 40], [40, 160, 70]]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(workdir: Path) -> Path:
    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg["case"] = CASE
    cfg["input"] = {"scan": str(DATA / "arm_mesh.ply"), "scan_units": "mm", "align": "keep"}
    # no sweep: the design is the config's own (7 cuts spread over E, n = 7; docs/fit.md)
    cfg["design"] = {"select": "manual", "cuts": 7, "polygon_degree": 7}
    path = workdir / "studio_arm.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def _snakemake(workdir: Path, config: Path, *targets: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--cores", "2",
                           "--configfile", str(config), "--directory", str(workdir), *targets],
                          cwd=workdir, capture_output=True, text=True, env=env_with_venv())
    assert proc.returncode == 0, f"snakemake failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    _chromium()
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed (make setup)")
    if not (DATA / "arm_mesh.ply").is_file():
        pytest.skip(f"bundled dataset missing: {DATA / 'arm_mesh.ply'} (make dataset)")
    from studio.app import Studio

    workdir = tmp_path_factory.mktemp("studio")
    config = _config(workdir)
    st = Studio(config, workdir, port=_free_port())
    assert st.wait_ready(600), "the studio did not get ready (the missing stages did not finish)"
    assert st.host == "127.0.0.1"
    yield st, workdir, config
    st.stop()


@pytest.fixture(scope="module")
def page(studio):
    from playwright.sync_api import sync_playwright

    st = studio[0]
    outside: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=_chromium(), args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1400, "height": 900}, accept_downloads=True)
        pg = context.new_page()
        pg.on("request", lambda r: outside.append(r.url)
              if urlparse(r.url).hostname not in ("127.0.0.1", None) and not r.url.startswith("data:") else None)
        pg.goto(st.url)
        pg.outside = outside
        yield pg
        browser.close()


def _field(pg, label: str):
    """The input of a viser control, found by its label."""
    return pg.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::div[contains(@class,'mantine-Flex-root')]"
                      "[1]//input").first


def _status(pg) -> str:
    return pg.locator("xpath=//strong[normalize-space()='status:']/..").first.inner_text()


def _wait_status(pg, pattern: str, timeout_s: float = 300.0) -> re.Match:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            m = re.search(pattern, _status(pg))
        except Exception:  # noqa: BLE001 - the page is still rendering the status line
            m = None
        if m:
            return m
        pg.wait_for_timeout(200)
    raise AssertionError(f"status never matched {pattern!r}; last: {_status(pg)!r}")


def _canvas(pg) -> np.ndarray:
    """Grey levels of the 3D view: the viewport left of the control panel, below the notices."""
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(pg.screenshot())).convert("L"), dtype=float)
    return img[200:, 320:1000]


def _drawn_canvas(pg, timeout_s: float = 60.0) -> np.ndarray:
    """The 3D view once the scene is drawn: the status line can arrive before WebGL has drawn the
    meshes on a busy machine, so wait (up to timeout_s) for the view to hold more than background."""
    t_end = time.monotonic() + timeout_s
    img = _canvas(pg)
    while img.std() <= 5.0 and time.monotonic() < t_end:
        pg.wait_for_timeout(500)
        img = _canvas(pg)
    return img


@pytest.mark.slow
def test_studio_in_chromium_edit_save_print_and_the_workflow_rebuilds_it(studio, page, tmp_path):
    st, workdir, config = studio
    pg = page
    first = _wait_status(pg, r"revision (\d+) · (preview|exact) · design ([0-9a-f]{12})")
    digest0 = first.group(3)
    before = _drawn_canvas(pg)
    assert before.std() > 5.0, "the 3D view is blank"

    # move the second cut one ellipse step up, typed into the cut heights
    heights = list(st.state.heights_mm)
    step = float(st.case.config["ellipses"]["step_mm"])
    heights[1] += step
    text = ", ".join(f"{h:g}" for h in heights)
    _field(pg, "cut heights (mm)").fill(text)
    m = _wait_status(pg, r"revision (\d+) · (preview|exact) · design ([0-9a-f]{12})", 30)
    t_end = time.monotonic() + 30
    while m.group(3) == digest0 and time.monotonic() < t_end:
        m = _wait_status(pg, r"revision (\d+) · (preview|exact) · design ([0-9a-f]{12})", 30)
    assert m.group(3) != digest0, "the design on the page did not change"
    t_end = time.monotonic() + 30                  # the redraw follows the status line on a busy machine
    after = _canvas(pg)
    while np.mean(np.abs(after - before) > 10) <= 0.001 and time.monotonic() < t_end:
        pg.wait_for_timeout(500)
        after = _canvas(pg)
    assert np.mean(np.abs(after - before) > 10) > 0.001, "the geometry on the canvas did not change"
    exact = _wait_status(pg, r"revision (\d+) · exact · design ([0-9a-f]{12})")
    assert st.state.heights_mm == tuple(heights)
    assert st.shown.kind == "exact" and exact.group(2) == st.shown.digest()

    # Save: the config the workflow accepts, with the heights shown
    saved = workdir / "results" / CASE / "studio" / "saved.yaml"      # Save writes only under results/{case}/
    _field(pg, "save as").fill(str(saved))
    pg.get_by_role("button", name="Save").click()
    pg.get_by_text(re.compile("saved .*saved.yaml")).wait_for(timeout=30_000)
    cfg = yaml.safe_load(saved.read_text())
    assert cfg["design"]["select"] == "manual" and cfg["design"]["heights_mm"] == heights

    # Print: the fabrication stage on the design shown, orthosis.3mf offered for download
    pg.get_by_role("button", name="Print").click()
    pg.get_by_text(re.compile(r"printed.*fold check")).wait_for(timeout=240_000)
    assert pg.get_by_text(re.compile("folded solid")).count() >= 1
    with pg.expect_download(timeout=30_000) as dl:
        pg.get_by_role("button", name="download orthosis.3mf").click()
    download = tmp_path / "downloaded.3mf"
    dl.value.save_as(download)

    # the workflow rebuilds the same design and the same 3MF from the saved config
    _snakemake(workdir, saved, f"results/{CASE}/fabrication/orthosis.3mf")
    _, shadow, design_dir, _ = st.exact
    ours, theirs = design_dir, workdir / "results" / CASE / "design"
    import json

    a, b = json.loads((ours / "design.json").read_text()), json.loads((theirs / "design.json").read_text())
    assert a["vertices_mm"] == b["vertices_mm"] and a["realised_vertices_mm"] == b["realised_vertices_mm"]
    for name in ("design.json", "crease_pattern.fold", "crease_pattern.svg"):
        assert (ours / name).read_bytes() == (theirs / name).read_bytes(), name
    rebuilt = (workdir / "results" / CASE / "fabrication" / "orthosis.3mf").read_bytes()
    assert download.read_bytes() == rebuilt, "the 3MF the studio offered differs from the workflow's"
    assert pg.outside == [], f"the page requested outside 127.0.0.1: {pg.outside[:5]}"


@pytest.mark.slow
def test_studio_survives_bad_edits_with_a_message(studio, page):
    st, _, _ = studio
    pg = page
    good = ", ".join(f"{h:g}" for h in st.state.heights_mm)
    _field(pg, "cut heights (mm)").fill("30, 61")
    pg.get_by_text(re.compile(r"error:.*design\.heights_mm.*61")).wait_for(timeout=30_000)
    _field(pg, "cut heights (mm)").fill("30, abc")
    pg.get_by_text(re.compile(r"error:.*design\.heights_mm.*not accepted")).wait_for(timeout=30_000)
    n = _field(pg, "polygon degree n")
    n.fill("2")
    n.press("Enter")
    pg.get_by_text(re.compile(r"error:.*polygon_degree")).wait_for(timeout=30_000)
    assert "Traceback" not in pg.content()
    n.fill("7")
    n.press("Enter")
    _field(pg, "cut heights (mm)").fill(good)
    m = _wait_status(pg, r"revision (\d+) · (preview|exact)", 60)
    assert int(m.group(1)) == st.rev                      # the server still answers: the newest edit is drawn


def _screen_point(camera, canvas: dict, point_m) -> tuple[float, float]:
    """Page pixel (x, y) of a scene point (m) seen by the client's camera (perspective, vertical fov)."""
    c, look, up = (np.asarray(v, dtype=float) for v in (camera.position, camera.look_at, camera.up_direction))
    fwd = (look - c) / np.linalg.norm(look - c)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    d = np.asarray(point_m, dtype=float) - c
    t = np.tan(camera.fov / 2.0) * (d @ fwd)
    ndc_x, ndc_y = (d @ right) / (t * camera.aspect), (d @ true_up) / t
    return (canvas["x"] + (0.5 + 0.5 * ndc_x) * canvas["width"],
            canvas["y"] + (0.5 - 0.5 * ndc_y) * canvas["height"])


@pytest.mark.slow
def test_dragging_the_base_plane_in_chromium_moves_the_crop(studio, page):
    """The crop's base handle dragged with the mouse: the crop follows the drag, new ellipses, redrawn."""
    st, _, _ = studio
    pg = page
    pg.get_by_text("Crop", exact=True).first.click()
    _field(pg, "drag the planes").check()
    pg.wait_for_timeout(1000)
    client = next(iter(st.server.get_clients().values()))
    base_mm = float(st.state.crop["base_mm"])
    z = base_mm * 1e-3
    camera = client.camera                       # side view of the base handle, level with it
    camera.up_direction = (0.0, 0.0, 1.0)
    camera.position = (0.0, -0.45, z)
    camera.look_at = (0.0, 0.0, z)
    pg.wait_for_timeout(1500)
    canvas = pg.locator("canvas").first.bounding_box()
    # grab the handle's z arrow (0.05 m long: studio.app) at 60 % of its length, drag it 10 mm down
    grab = _screen_point(camera, canvas, (0.0, 0.0, z + 0.03))
    drop = _screen_point(camera, canvas, (0.0, 0.0, z + 0.02))
    rev = st.rev
    pg.mouse.move(*grab)
    pg.mouse.down()
    for k in range(1, 11):
        pg.mouse.move(grab[0] + (drop[0] - grab[0]) * k / 10, grab[1] + (drop[1] - grab[1]) * k / 10)
        pg.wait_for_timeout(50)
    pg.mouse.up()
    t_end = time.monotonic() + 30
    while st.rev == rev and time.monotonic() < t_end:
        time.sleep(0.1)
    assert st.rev > rev, "the drag did not reach the server"
    moved = float(st.state.crop["base_mm"])
    assert abs(moved - (base_mm - 10.0)) < 2.0, (base_mm, moved)
    assert st.state.crop_edited
    t_end = time.monotonic() + 120            # new ellipses for the new crop, then the redraw
    m = _wait_status(pg, r"revision (\d+) · (preview|exact)", 120)
    while int(m.group(1)) < rev + 1 and time.monotonic() < t_end:
        pg.wait_for_timeout(200)
        m = _wait_status(pg, r"revision (\d+) · (preview|exact)", 120)
    assert int(m.group(1)) >= rev + 1, _status(pg)
    assert abs(float(_field(pg, "base (mm)").input_value()) - moved) < 0.51    # the typed field follows
    assert "error" not in st.message_md.content.lower(), st.message_md.content


@pytest.mark.parametrize("args, key", [(["--port", "0"], "--port"), (["--cloud-points", "0"], "--cloud-points")])
def test_studio_refuses_bad_options_in_one_line(args, key, capsys):
    from orthosis.cli import main

    assert main(["studio", "--config", str(REPO / "configs" / "config.yaml"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and "expected" in err[0]


def test_studio_says_when_its_port_is_taken(capsys):
    """viser would move to the next free port; the studio refuses instead, in one line."""
    import socket

    from orthosis.cli import main

    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        assert main(["studio", "--config", str(REPO / "configs" / "config.yaml"), "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--port: {port} is taken" in err[0] and "expected a free port" in err[0]



# -- the studio's one door (studio/door.py) and where Save may write --------------------------------
def _http(url, headers=None):
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def _ws(st, origin, cookie=None):
    """Open the studio's websocket as a client would; the handshake's HTTP status (101 when it opened)."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    headers = {"Cookie": cookie} if cookie else {}
    try:
        with connect(f"ws://{st.host}:{st.port}/", origin=origin, additional_headers=headers,
                     subprotocols=["viser-v" + __import__("viser").__version__], open_timeout=10):
            return 101
    except InvalidStatus as exc:
        return exc.response.status_code


def test_the_page_needs_the_token_and_sets_its_cookie(studio):
    st = studio[0]
    base = f"http://{st.host}:{st.port}/"
    assert _http(base)[0] == 403
    assert _http(base + "?token=not-the-token")[0] == 403
    status, headers, body = _http(st.url)
    assert status == 200 and b"<html" in body.lower()
    cookie = headers.get("Set-Cookie", "")
    assert st.door.token in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie


def test_a_hostile_client_cannot_open_the_websocket(studio):
    st = studio[0]
    own = f"http://{st.host}:{st.port}"
    cookie = f"{st.door.cookie}={st.door.token}"
    assert _ws(st, "http://evil.example", cookie) == 403          # another site's page, even with the cookie
    assert _ws(st, own) == 403                                    # the right origin without the token
    assert _ws(st, own, f"{st.door.cookie}=guess") == 403
    assert _ws(st, own, cookie) == 101                            # the studio's own page


def test_save_writes_only_where_it_may(studio, tmp_path):
    from pipeline.errors import InputError

    st, workdir, _ = studio
    results = workdir / "results" / CASE
    for bad, why in [(tmp_path / "outside.yaml", "outside where the studio saves"),
                     (results / ".." / ".." / "escape.yaml", "outside where the studio saves"),
                     (REPO / "README.md", "outside where the studio saves"),
                     (results / "studio" / "notes.txt", "expected a file name ending in .yaml")]:
        with pytest.raises(InputError, match=why):
            st.save(bad)
        assert not (tmp_path / "outside.yaml").exists() and not (workdir / "escape.yaml").exists()
    link = results / "studio" / "link.yaml"                        # a link that leads out is outside too
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(tmp_path / "target.yaml")
    with pytest.raises(InputError, match="outside where the studio saves"):
        st.save(link)
    assert not (tmp_path / "target.yaml").exists()
    target = results / "studio" / "kept.yaml"
    target.write_text("# mine\n")
    with pytest.raises(InputError, match="exists; tick 'overwrite an existing file'"):
        st.save(target)
    assert target.read_text() == "# mine\n"
    assert st.save(target, overwrite=True) == target.resolve() and "design" in yaml.safe_load(target.read_text())


def test_save_never_writes_a_tracked_file(studio, tmp_path):
    """A file git tracks is refused even inside the results folder (e.g. a results/ kept under git)."""
    from pipeline.errors import InputError

    st, workdir, _ = studio
    folder = workdir / "results" / CASE / "studio" / "tracked"
    folder.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "init", "-q", str(folder)], check=True)
    (folder / "t.yaml").write_text("a: 1\n")
    subprocess.run(["git", "-C", str(folder), "add", "t.yaml"], check=True)
    with pytest.raises(InputError, match="is a file git tracks"):
        st.save(folder / "t.yaml", overwrite=True)
    assert (folder / "t.yaml").read_text() == "a: 1\n"

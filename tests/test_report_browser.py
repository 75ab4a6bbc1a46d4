"""The Snakemake report opened in a real headless browser (Debian's chromium), as a user would.

Builds ``report.html`` with ``snakemake --report`` for a finished run and checks, in chromium:
the report's JavaScript runs and lists the five categories, every figure decodes as an
image, every metrics table loads, the report's own viewer shows a figure, and a screenshot
of it is not blank.  Also that the HTML is self-contained (no external scripts or styles).

Which run: the workdir in ``$ORTHOSIS_REPORT_WORKDIR`` (with its config in
``$ORTHOSIS_REPORT_CONFIG``, default ``configs/config.yaml``); else the repository's own run of
the default case when it is complete; else a fast case built here in a temporary folder
(the bundled arm mesh as a scan, a one-point sweep; a few minutes on two cores).
Set ``ORTHOSIS_REPORT_NO_BUILD=1`` to skip instead of building.

Skips with the reason when chromium is missing (``bash scripts/install_chromium.sh``) or
the Snakefile does not include the report rules yet.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import DATA, REPO, env_with_venv

pytestmark = pytest.mark.slow

SNAKEFILE = Path(os.environ.get("ORTHOSIS_SNAKEFILE", REPO / "Snakefile"))
CATEGORIES = ["Reconstruction", "Ellipses", "Design", "Design space", "Fabrication"]
# figures the report must carry (stage figures and workflow/rules/report.smk), by file name
EXPECTED = {
    "Reconstruction": ["reconstruction_cloud.png", "reconstruction_metrics.html", "landmarks.png", "crop.png"],
    "Ellipses": ["ellipses_cuts.png", "ellipses_residuals.png", "ellipses_metrics.html"],
    "Design": ["design_on_arm.png", "design_crease_pattern.png", "design_metrics.html"],
    "Design space": ["violations.png", "filter_counts.png", "top_designs.png", "sweep_top_designs.html"],
    "Fabrication": ["render.png", "folded_on_arm.png", "fabrication_ticket.html"],
}
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio",
                  # offline: a self-contained report needs no network
                  "--host-resolver-rules=MAP * ~NOTFOUND"]

# Injected into a copy of report.html.  While the page is parsed it puts every image result
# into hidden <img> elements (so the window's load event waits until the browser has decoded
# them); on load it reads their sizes, parses every HTML result, drives the report's own
# React app (each category's menu, the viewer) synchronously with ReactDOM.flushSync and writes
# a JSON summary into the DOM, all before chromium dumps the DOM or takes the screenshot.
CHECK_JS = r"""
<script>
(function () {
  const out = {categories: Object.keys(categories), results: [], shown: null, listed: {}, errors: []};
  const box = document.createElement("div");
  box.style.display = "none";
  document.body.appendChild(box);
  const imgs = {};
  for (const [path, entry] of Object.entries(results)) {
    if (entry.mime_type.startsWith("image/")) {
      const img = document.createElement("img");
      img.src = entry.data_uri;
      box.appendChild(img);
      imgs[path] = img;
    }
  }
  const now = (f) => (window.ReactDOM && ReactDOM.flushSync) ? ReactDOM.flushSync(f) : f();
  const dataText = (uri) => {
    const bytes = Uint8Array.from(atob(uri.slice(uri.indexOf(",") + 1)), (c) => c.charCodeAt(0));
    return new TextDecoder().decode(bytes);
  };
  window.addEventListener("load", function () {
    try {
      for (const [path, entry] of Object.entries(results)) {
        const rec = {path: path, name: entry.name, mime: entry.mime_type, ok: false,
                     caption: (entry.caption || "").length};
        try {
          if (imgs[path]) {
            const img = imgs[path];
            rec.width = img.naturalWidth; rec.height = img.naturalHeight;
            rec.ok = img.complete && img.naturalWidth > 0;
          } else if (entry.mime_type === "text/html") {
            const doc = new DOMParser().parseFromString(dataText(entry.data_uri), "text/html");
            rec.tables = doc.querySelectorAll("table").length; rec.rows = doc.querySelectorAll("tr").length;
            rec.ok = rec.tables > 0 && rec.rows > 1;
          } else {
            rec.ok = true;
          }
        } catch (e) { rec.error = String(e); }
        out.results.push(rec);
      }
      for (const cat of Object.keys(categories)) {     // each category's menu lists its results
        now(() => app.setView({navbarMode: "menu"}));   // back to "Results", as a user clicks
        now(() => app.showCategory(cat));
        out.listed[cat] = document.body.innerText;
      }
      const wanted = decodeURIComponent((location.hash || "").replace(/^#show=/, ""));
      const target = results[wanted] ? wanted : Object.keys(imgs)[0];
      const home = Object.keys(categories).find((c) => Object.values(categories[c]).some((l) => l.includes(target)));
      if (home) { now(() => app.setView({navbarMode: "menu"})); now(() => app.showCategory(home)); }
      now(() => app.setView({content: "img", contentPath: results[target].data_uri, resultPath: target}));
      const shown = Array.from(document.querySelectorAll("img")).find(
        (i) => i.src === results[target].data_uri && !box.contains(i));
      out.shown = {path: target, found: !!shown, width: shown ? shown.naturalWidth : 0};
    } catch (e) { out.errors.push(String(e && e.stack || e)); }
    const pre = document.createElement("pre");
    pre.id = "orthosis-report-check";
    pre.style.display = "none";
    pre.textContent = JSON.stringify(out);
    document.body.appendChild(pre);
  });
})();
</script>
"""


def _chromium() -> str:
    for cand in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")):
        if cand and Path(cand).is_file():
            return cand
    pytest.skip("chromium not found (install it with `bash scripts/install_chromium.sh`, or set $CHROMIUM)")


def _env() -> dict:
    env = env_with_venv()
    # the stage packages from this checkout, whatever the working directory
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("DISPLAY", None)                    # render off screen, as on a server
    return env


def _snakemake(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(SNAKEFILE), *args],
                          cwd=cwd, capture_output=True, text=True, env=_env())
    if check and proc.returncode != 0:
        raise AssertionError(f"snakemake {' '.join(args)} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}")
    return proc


def _fast_config(workdir: Path) -> Path:
    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg["case"] = "report_arm"
    cfg["input"].update({"photos": None, "scan": str(DATA / "arm_mesh.ply"), "scan_units": "mm", "align": "keep"})
    cfg.setdefault("design", {})["select"] = "auto"
    # n = 7: a 5-sided shell cannot keep the default clearance on this forearm (docs/fit.md)
    cfg["sweep"] = {"cuts": [7], "polygon_degrees": [7], "weights": [[10, 1]], "shards": 2}
    path = workdir / "report_arm.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def _complete(workdir: Path, config: Path) -> bool:
    """Every output of the run exists and is newer than its inputs (changed code or params are fine here)."""
    proc = _snakemake("-n", "--cores", "1", "--rerun-triggers", "mtime", "--configfile", str(config),
                      "--directory", str(workdir), cwd=workdir, check=False)
    return proc.returncode == 0 and "Nothing to be done" in proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def report_html(tmp_path_factory) -> Path:
    _chromium()
    rules = _snakemake("--list-rules", "--cores", "1", cwd=REPO, check=False).stdout
    if "report_reconstruction" not in rules:
        pytest.skip("the Snakefile does not include workflow/rules/report.smk yet (no report_* rules)")
    if os.environ.get("ORTHOSIS_REPORT_WORKDIR"):
        workdir = Path(os.environ["ORTHOSIS_REPORT_WORKDIR"]).resolve()
        config = Path(os.environ.get("ORTHOSIS_REPORT_CONFIG", REPO / "configs" / "config.yaml")).resolve()
        if not _complete(workdir, config):
            pytest.skip(f"$ORTHOSIS_REPORT_WORKDIR={workdir}: the run of {config} is not complete")
    elif _complete(REPO, REPO / "configs" / "config.yaml"):
        workdir, config = REPO, REPO / "configs" / "config.yaml"
    else:
        if os.environ.get("ORTHOSIS_REPORT_NO_BUILD"):
            pytest.skip("no completed run (make run, or set $ORTHOSIS_REPORT_WORKDIR) and ORTHOSIS_REPORT_NO_BUILD is set")
        if not (DATA / "arm_mesh.ply").is_file():
            pytest.skip(f"bundled dataset missing: {DATA / 'arm_mesh.ply'} (make dataset)")
        workdir = tmp_path_factory.mktemp("report_run")
        config = _fast_config(workdir)
        _snakemake("--cores", "2", "--configfile", str(config), "--directory", str(workdir), cwd=workdir)
    case = yaml.safe_load(config.read_text())["case"]
    out = tmp_path_factory.mktemp("report") / "report.html"
    _snakemake("--cores", "1", "--configfile", str(config), "--directory", str(workdir), "--report", str(out),
               cwd=workdir)
    assert out.is_file() and out.stat().st_size > 100_000
    print(f"report of case {case} in {workdir}: {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return out


def _run_chromium(args: list[str], profile: Path, timeout: int = 180) -> subprocess.CompletedProcess:
    cmd = [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "HOME": str(profile)})


def _inject(text: str) -> str:
    """The report with CHECK_JS just before its closing body tag (the last one: scripts contain others)."""
    k = text.rfind("</body>")
    assert k > 0, "report.html has no </body>"
    return text[:k] + CHECK_JS + text[k:]


def _dump_dom(page: Path, profile: Path) -> str:
    proc = _run_chromium(["--virtual-time-budget=5000", "--dump-dom", page.as_uri()], profile)
    assert proc.returncode == 0, f"chromium --dump-dom failed ({proc.returncode}):\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_report_is_self_contained(report_html):
    text = report_html.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", text), "a <script src=...> would need the network"
    assert not re.search(r"<link[^>]+stylesheet[^>]+href=[\"']https?:", text), "external stylesheet"
    for cat in CATEGORIES:
        assert f'"{cat}"' in text, f"category {cat!r} missing from the report"


def test_report_figures_load_in_chromium(report_html, tmp_path):
    page = tmp_path / "report_check.html"
    text = report_html.read_text(encoding="utf-8")
    page.write_text(_inject(text), encoding="utf-8")
    dom = _dump_dom(page, tmp_path / "profile")
    m = re.search(r'<pre id="orthosis-report-check"[^>]*>(.*?)</pre>', dom, re.S)
    assert m, "the check script did not finish in chromium (JavaScript error in the report?)"
    check = json.loads(html.unescape(m.group(1)))
    assert check["errors"] == [], check["errors"]
    assert set(CATEGORIES) <= set(check["categories"]), check["categories"]

    by_name: dict[str, list[dict]] = {}
    for rec in check["results"]:
        by_name.setdefault(rec["name"], []).append(rec)
    bad = [f"{r['path']}: {r.get('error', 'did not load')}" for r in check["results"] if not r["ok"]]
    assert bad == [], "results that did not load in chromium:\n" + "\n".join(bad)
    for cat, names in EXPECTED.items():
        for name in names:
            assert name in by_name, f"{cat}: {name} not in the report"
            for rec in by_name[name]:
                assert rec["caption"] > 40, f"{rec['path']}: no caption"
                if rec["mime"] == "image/png":
                    assert rec["width"] >= 300 and rec["height"] >= 200, rec
        # the report's own menu lists the category's results once it is opened
        listed = check["listed"].get(cat, "")
        assert all(n in listed for n in names), f"{cat}: menu does not list all of {names}"
    assert check["shown"]["found"], check["shown"]     # the viewer shows the figure


def test_report_screenshot_is_not_blank(report_html, tmp_path):
    """The report's viewer showing the cloud render, as a PNG screenshot from chromium."""
    page = tmp_path / "report_show.html"
    text = report_html.read_text(encoding="utf-8")
    page.write_text(_inject(text), encoding="utf-8")
    target = re.search(r'"([^"]*/reconstruction_cloud\.png)"', text).group(1)
    shot = tmp_path / "screenshot.png"
    proc = _run_chromium(["--virtual-time-budget=5000", "--window-size=1400,1000", f"--screenshot={shot}",
                          page.as_uri() + "#show=" + target], tmp_path / "profile")
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-3000:]
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape[0] >= 500 and img.shape[1] >= 700
    assert img.std() > 10.0, f"screenshot looks blank (pixel std {img.std():.1f})"
    share_dark = float((img < 200).mean())
    assert share_dark > 0.02, f"screenshot has almost no content ({share_dark:.1%} non-white)"

"""Benchmark: the studio's latency, from an edit on the page to the updated geometry on the page.

Opens the studio (studio.app.Studio, in this process) in Debian's chromium through Playwright,
types an edit into a control and times until the page's status line shows the new revision
drawn (the geometry messages go over the same websocket before the status line, so the
geometry is on the page then).  Edits, each repeated ``--repeats`` times, alternating between
two values:

* cut height: the second cut moved one ellipse step and back (target: 1 s);
* n: polygon degree 7 <-> 6 (target: 1 s);
* weights: w_length 10 <-> 5 (target: 1 s);
* crop: crop.base_mm lowered by 1 mm at a time, new ellipses every time (the stack of a crop
  is cached, so each timed crop is a new one; target: 3 s).  The crop stage's cleaning of the
  cloud does not depend on the crop and is done once, before the timed edits; its time is
  printed apart.

Median and p95 per edit, and beside them the server's own share (edit received -> geometry sent, from
the status line; the rest is the page: typing, websocket, drawing).  Baseline, in the same process on
the same states: what a cut height change cost before the studio, the design stage run again (design.stage.run_design, the
workflow's design rule without Snakemake's start-up); ratio = baseline median / ours median.
With ``--no-browser`` (or without chromium/playwright) the latency is measured in the server
(edit -> geometry sent), not on the page; the script says which.  Without a GPU chromium draws
with SwiftShader and paces its frames to a virtual display: most of the page's share is that
pacing (``--chromium-arg=--disable-frame-rate-limit`` lifts it; docs/studio.md has both figures).

    .venv/bin/python bench/bench_studio.py                        # bundled arm mesh as a scan, temp folder
    .venv/bin/python bench/bench_studio.py --config configs/config.yaml --workdir .   # a finished run
    .venv/bin/python bench/bench_studio.py --repeats 20 --baseline-repeats 3

Exit status 1 when a median or p95 misses its target.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TARGET_S = {"cut height": 1.0, "n": 1.0, "weights": 1.0, "crop": 3.0}


def p95(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(0.95 * (len(xs) - 1))))]


SERVER_S: list[float] = []      # per timed edit: the server's own edit -> geometry sent (its status line)


def server_ms(status: str) -> None:
    """Record the server's time of a drawn revision (the status line ends '· <ms> ms' for a preview)."""
    import re

    m = re.search(r"· (\d+) ms", status)
    SERVER_S.append(float(m.group(1)) / 1e3 if m else float("nan"))


def scan_case(folder: Path) -> Path:
    import yaml

    cfg = yaml.safe_load((REPO / "configs" / "config.yaml").read_text())
    cfg.update(case="bench_studio", input={"scan": str(REPO / "data/synthetic_arm/arm_mesh.ply"), "scan_units": "mm",
                                           "align": "keep"}, design={"select": "manual", "cuts": 7, "polygon_degree": 7})
    path = folder / "bench_studio.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def chromium() -> str | None:
    for cand in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if cand and Path(cand).is_file():
            return cand
    return None


class PageDriver:
    """Edits typed into the page; the time until the status line shows the revision and the page has
    drawn the frame after it (so an edit never starts while the last one's frame is still drawn)."""

    def __init__(self, st, exe: str, extra_args: tuple[str, ...] = ()):
        from playwright.sync_api import sync_playwright

        self.st = st
        self._pw = sync_playwright().start()
        self.browser = self._pw.chromium.launch(executable_path=exe, args=[
            "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", *extra_args])
        self.page = self.browser.new_page(viewport={"width": 1400, "height": 900})
        self.page.goto(st.url)
        self.wait_drawn(self.st.rev, 600)

    def field(self, label: str):
        return self.page.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::div[contains(@class,"
                                 "'mantine-Flex-root')][1]//input").first

    def status(self) -> str:
        return self.page.locator("xpath=//strong[normalize-space()='status:']/..").first.inner_text()

    def wait_drawn(self, rev: int, timeout_s: float = 60.0) -> str:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            text = self.status()
            if f"revision {rev} · preview" in text or f"revision {rev} · exact" in text:
                # the status shows when the page takes the revision's messages; the geometry is on
                # screen once that frame is drawn: when the next animation frame begins
                self.page.evaluate("() => new Promise(r => requestAnimationFrame(() => r()))")
                return text
            if f"revision {rev} · not drawn" in text:
                raise RuntimeError(f"revision {rev} was refused: {self.st.message_md.content}")
            self.page.wait_for_timeout(5)
        raise RuntimeError(f"revision {rev} not drawn within {timeout_s} s: {self.status()!r}")

    def edit(self, label: str, value: str, enter: bool = False) -> float:
        rev = self.st.rev + 1
        t0 = time.perf_counter()
        self.field(label).fill(value)
        if enter:
            self.field(label).press("Enter")
        server_ms(self.wait_drawn(rev))
        return time.perf_counter() - t0

    def close(self):
        self.browser.close()
        self._pw.stop()


class ServerDriver:
    """The same edits made on the server's state (no browser): edit -> geometry sent."""

    def __init__(self, st):
        self.st = st

    def edit(self, label: str, value: str, enter: bool = False) -> float:
        from dataclasses import replace

        from studio.app import parse_numbers

        st = self.st
        s = st.state
        if label == "cut heights (mm)":
            new = replace(s, heights_mm=parse_numbers(value, "h"))
        elif label == "polygon degree n":
            new = replace(s, polygon_degree=int(value))
        elif label == "weight length":
            new = replace(s, weights=(float(value), s.weights[1]))
        else:
            crop = dict(s.crop, base_mm=float(value))
            new = replace(s, crop=crop, crop_edited=crop != st.live.base_crop)
        t0 = time.perf_counter()
        st.set_state(new)
        rev = st.rev
        while f"revision {rev} ·" not in st.status_md.content:
            time.sleep(0.002)
        server_ms(st.status_md.content)
        return time.perf_counter() - t0

    def close(self):
        pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="a case config (default: the bundled arm mesh as a scan)")
    ap.add_argument("--workdir", default=None, help="where its results/ are (default: a temporary folder)")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--baseline-repeats", type=int, default=3)
    ap.add_argument("--no-browser", action="store_true", help="time in the server, without chromium")
    ap.add_argument("--port", type=int, default=8099)
    ap.add_argument("--chromium-arg", action="append", default=[], metavar="FLAG",
                    help="an extra chromium flag (repeatable), e.g. --chromium-arg=--disable-frame-rate-limit")
    args = ap.parse_args()

    from studio.app import Studio

    tmp = None
    if args.config is None:
        tmp = Path(tempfile.mkdtemp(prefix="bench_studio_"))
        config, workdir = scan_case(tmp), tmp
    else:
        config, workdir = Path(args.config), Path(args.workdir or ".")
    t0 = time.perf_counter()
    st = Studio(config, workdir, port=args.port)
    if not st.wait_ready(1800):
        print("the studio did not get ready")
        return 1
    print(f"studio ready in {time.perf_counter() - t0:.1f} s (missing stages run: {tmp is not None})")
    exe = None if args.no_browser else chromium()
    try:
        import playwright  # noqa: F401
    except ImportError:
        exe = None
    driver = PageDriver(st, exe, tuple(args.chromium_arg)) if exe else ServerDriver(st)
    where = (f"on the page (chromium, Playwright{', ' + ' '.join(args.chromium_arg) if args.chromium_arg else ''})"
             if exe else "in the server (no browser)")
    t_clean = time.perf_counter()
    st.live.cleaned()
    t_clean = time.perf_counter() - t_clean
    s0 = st.state
    step = float(st.case.config["ellipses"]["step_mm"])
    h0 = list(s0.heights_mm)
    h1 = list(h0)
    h1[1] += step
    fmt = lambda h: ", ".join(f"{x:g}" for x in h)  # noqa: E731
    plans = {
        "cut height": ("cut heights (mm)", [fmt(h1), fmt(h0)], False),
        "n": ("polygon degree n", [str(s0.polygon_degree - 1), str(s0.polygon_degree)], True),
        "weights": ("weight length", ["5", str(s0.weights[0])], True),
    }
    base0 = float(s0.crop["base_mm"])
    crops = [f"{base0 - (k + 1):g}" for k in range(args.repeats)]     # each a new crop (whole mm: the field's step)
    times: dict[str, list[float]] = {}
    server: dict[str, list[float]] = {}
    for name, (label, values, enter) in plans.items():
        driver.edit(label, values[0], enter)          # one untimed edit first (imports, caches): a change
        SERVER_S.clear()
        times[name] = [driver.edit(label, values[(k + 1) % 2], enter) for k in range(args.repeats)]
        server[name] = list(SERVER_S)
        print(f"{name}: {', '.join(f'{t:.3f}' for t in times[name])} s (server: "
              f"{', '.join(f'{t:.3f}' for t in server[name])} s)", flush=True)
    if isinstance(driver, PageDriver):          # the Crop folder starts closed
        driver.page.get_by_text("Crop", exact=True).first.click()
        driver.page.wait_for_timeout(300)
    SERVER_S.clear()
    times["crop"] = [driver.edit("base (mm)", v, True) for v in crops]
    server["crop"] = list(SERVER_S)
    driver.edit("base (mm)", f"{base0:g}", True)

    # baseline: the design stage rerun for the same cut height change
    from design.stage import run_design

    st._runner.stop()
    design = dict(st.case.config["design"], select="manual", polygon_degree=s0.polygon_degree,
                  weights=list(s0.weights))
    base_t = []
    out = Path(tempfile.mkdtemp(prefix="bench_studio_design_"))
    for k in range(args.baseline_repeats):
        design["heights_mm"] = h1 if k % 2 == 0 else h0
        t = time.perf_counter()
        run_design(st.case.results / "ellipses.json", out, design, cloud_ply=st.case.results / "reconstruction/points.ply")
        base_t.append(time.perf_counter() - t)
    driver.close()
    st.stop()

    load = os.getloadavg()
    print(f"\nlatency {where}, {args.repeats} edits each; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; "
          f"nproc {os.cpu_count()}")
    print(f"cleaning the cloud once for crop edits: {t_clean:.2f} s")
    print(f"{'edit':<12} {'median s':>9} {'p95 s':>7} {'target s':>9}  ok   server median / p95 s")
    ok = True
    for name, xs in times.items():
        med, q = statistics.median(xs), p95(xs)
        good = med <= TARGET_S[name] and q <= TARGET_S[name]
        ok &= good
        sv = [t for t in server[name] if t == t]
        sv_text = f"{statistics.median(sv):.3f} / {p95(sv):.3f}" if sv else "-"
        print(f"{name:<12} {med:9.3f} {q:7.3f} {TARGET_S[name]:9.1f}  {'yes' if good else 'NO ':<3}  {sv_text}")
    bmed = statistics.median(base_t)
    print(f"\nbaseline (design stage rerun for a cut height change, {len(base_t)} runs): median {bmed:.2f} s; "
          f"ratio baseline / ours (cut height) {bmed / statistics.median(times['cut height']):.0f}x")
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    shutil.rmtree(out, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

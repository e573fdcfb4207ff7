"""The HTML report, written through the real CLI, drawn in headless Chromium and as PNGs."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import websocket
from conftest import run_cli
from PIL import Image
from scipy import ndimage

from lake.catalog import connect
from lake.delta import committed_files
from lake.writer import retract_episode
from viz.report import FIGURES
from viz.report.style import PARETO_SCALE

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-port=0",
    "--remote-allow-origins=*",
    "--window-size=1400,1000",
)
BROWSER_TIMEOUT_S = 90.0


class Page:
    """One headless Chromium tab driven over the DevTools protocol; every event is kept."""

    def __init__(self, profile_dir: Path) -> None:
        binary = shutil.which("chromium")
        if binary is None:
            pytest.fail("Debian's chromium is not installed: `make chromium` installs it")
        self.process = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile_dir}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        port_file = profile_dir / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.monotonic() > deadline or self.process.poll() is not None:
                self.close()
                raise AssertionError("chromium did not open its DevTools port")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            target = next(t for t in json.load(r) if t["type"] == "page")
        self.ws = websocket.create_connection(target["webSocketDebuggerUrl"], timeout=10)
        self.events: list[dict] = []
        self._id = 0

    def send(self, method: str, **params) -> dict:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == self._id:
                if "error" in message:
                    raise AssertionError(f"{method}: {message['error']}")
                return message["result"]
            self.events.append(message)

    def wait_for(self, method: str, timeout_s: float) -> None:
        """Read events until one named `method` has arrived (it may have already)."""
        deadline = time.monotonic() + timeout_s
        while not any(e.get("method") == method for e in self.events):
            if time.monotonic() > deadline:
                raise AssertionError(f"no {method} within {timeout_s} s")
            self.events.append(json.loads(self.ws.recv()))

    def evaluate(self, expression: str):
        result = self.send("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    def close(self) -> None:
        if getattr(self, "ws", None) is not None:
            self.ws.close()
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def screenshot_charts(page: Page, folder: Path) -> list[Path]:
    """Each drawn chart as the browser shows it, `<folder>/<key>.browser.png` (to look at)."""
    folder.mkdir(parents=True, exist_ok=True)
    boxes = page.evaluate(
        """Array.from(document.querySelectorAll('.chart')).map(div => {
             const b = div.getBoundingClientRect();
             return [div.dataset.figure, b.left + window.scrollX, b.top + window.scrollY,
                     b.width, b.height];
           })"""
    )
    shots = []
    for key, x, y, width, height in boxes:
        clip = {"x": x, "y": y, "width": max(width, 1), "height": max(height, 1), "scale": 1}
        shot = page.send("Page.captureScreenshot", format="png", clip=clip,
                         captureBeyondViewport=True)  # fmt: skip
        path = folder / f"{key}.browser.png"
        path.write_bytes(base64.b64decode(shot["data"]))
        shots.append(path)
    return shots


def open_report(index: Path, profile_dir: Path, screenshots: Path | None = None) -> dict:
    """Load the report, wait until every chart is embedded, and say what the page did."""
    page = Page(profile_dir)
    try:
        for domain in ("Network", "Runtime", "Log", "Page"):
            page.send(f"{domain}.enable")
        page.send("Page.navigate", url=index.resolve().as_uri())
        page.wait_for("Page.loadEventFired", BROWSER_TIMEOUT_S)  # the page's own context exists
        deadline = time.monotonic() + BROWSER_TIMEOUT_S
        state = None
        while state not in ("done", "failed"):
            if time.monotonic() > deadline:
                raise AssertionError(f"the report did not finish drawing in {BROWSER_TIMEOUT_S} s")
            time.sleep(0.2)
            state = page.evaluate("document.body ? document.body.dataset.rendered || null : null")
        charts = page.evaluate(
            """Array.from(document.querySelectorAll('.chart')).map(div => {
                 const c = div.querySelector('canvas, svg');
                 if (!c) return [div.dataset.figure, null, 0, 0, 0];
                 const box = c.getBoundingClientRect();
                 let inked = 0;  // pixels that are not blank: the chart drew something
                 if (c.tagName === 'CANVAS') {
                   const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                   for (let i = 0; i < d.length; i += 4)
                     if (d[i + 3] > 0 && (d[i] < 240 || d[i + 1] < 240 || d[i + 2] < 240)) inked++;
                 } else { inked = c.querySelectorAll('path, rect, line').length; }
                 return [div.dataset.figure, c.tagName, box.width, box.height, inked];
               })"""
        )
        status = page.evaluate("window.ringlakeReport")
        shots = screenshot_charts(page, screenshots) if screenshots is not None else []
        # work every selector once: a scenario picked, a phase shown alone
        selectors = page.evaluate(
            """(() => {
                 const selects = Array.from(document.querySelectorAll('.chart select'));
                 for (const s of selects) {
                   s.value = s.options[s.options.length - 1].value;
                   s.dispatchEvent(new Event('change'));
                 }
                 const radios = Array.from(document.querySelectorAll('.chart input[type=radio]'));
                 if (radios.length) radios[radios.length - 1].click();
                 return selects.length + radios.length;
               })()"""
        )
        time.sleep(0.5)
        page.send("Runtime.evaluate", expression="1")  # flush events queued so far
        return {
            "state": state,
            "charts": charts,
            "status": status,
            "selectors": selectors,
            "events": page.events,
            "screenshots": shots,
        }
    finally:
        page.close()


def problems(events: list[dict]) -> tuple[list[str], list[str]]:
    """(console errors and uncaught exceptions, requests for anything but the report file)."""
    errors, requests = [], []
    for e in events:
        method, params = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
            errors.append(
                " ".join(str(a.get("value", a.get("description"))) for a in params["args"])
            )
        elif method == "Runtime.exceptionThrown":
            errors.append(params["exceptionDetails"].get("text", "exception"))
        elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
            errors.append(params["entry"]["text"])
        elif method == "Network.requestWillBeSent":
            url = params["request"]["url"]
            if not url.startswith(("file://", "data:")):
                requests.append(url)
    return errors, requests


@pytest.fixture(scope="module")
def report(smoke_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    # the smoke episodes are too short to settle, so the game figures read every cell after
    # loading (`--window loaded`); the smoke profile has no single-class rings (`idm_error`)
    result = run_cli("viz", "report", "--lake", str(smoke_lake), "--run", "smoke",
                     "--out", str(out), "--png", "--window", "loaded")  # fmt: skip
    assert "figure(s) drawn" in result.stdout
    return out / "smoke"


@pytest.fixture(scope="module")
def drawn(report: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    return open_report(
        report / "index.html", tmp_path_factory.mktemp("chromium"), report / "browser"
    )


def expected_keys(report: Path) -> list[str]:
    return [key for key, *_ in FIGURES if (report / "figures" / f"{key}.vl.json").exists()]


def test_report_draws_every_figure_offline(report: Path, smoke_lake: Path, drawn: dict) -> None:
    errors, requests = problems(drawn["events"])
    assert drawn["state"] == "done", drawn["status"]
    assert errors == []
    assert requests == []
    keys = expected_keys(report)
    with connect(smoke_lake) as con:
        phases = {p for (p,) in con.execute("select distinct phase from episodes").fetchall()}
    assert phases == {"train", "eval", "baseline", "keep", "random", "seek"}
    # a full lake draws every figure but the IDM rings' error (the smoke run has no rings) and
    # the fleets' split (it has one fleet; tests/test_fleets.py draws it)
    assert keys == [key for key, *_ in FIGURES if key not in ("idm_error", "fleets")]
    assert sorted(drawn["status"]["drawn"]) == sorted(keys)
    assert drawn["selectors"] >= 2  # the scenario pickers and the phase buttons
    for key, tag, width, height, inked in drawn["charts"]:
        assert tag in ("CANVAS", "svg"), key
        assert width >= 200 and height >= 150, (key, width, height)
        assert inked >= 2000, (key, inked)  # marks, not an empty frame


def test_report_is_self_contained(report: Path) -> None:
    page = (report / "index.html").read_text()
    assert "cdn.jsdelivr" not in page and "<script src" not in page
    assert "vegaEmbed" in page


def test_each_figure_exports_to_png_at_twice_the_size_and_to_svg(report: Path, drawn: dict) -> None:
    from viz.report import PNG_SCALE

    in_browser = {key: (width, height) for key, _, width, height, _ in drawn["charts"]}
    for key in expected_keys(report):
        with Image.open(report / "figures" / f"{key}.png") as image:
            assert image.width >= 400 and image.height >= 300, key
            assert len(image.convert("RGB").getcolors(1 << 24) or []) > 3, key  # not blank
            # the same chart as the browser draws it, at PNG_SCALE pixels per CSS pixel
            width, height = in_browser[key]
            assert abs(image.width - PNG_SCALE * width) <= 0.02 * PNG_SCALE * width, key
            assert abs(image.height - PNG_SCALE * height) <= 0.02 * PNG_SCALE * height, key
        svg = (report / "figures" / f"{key}.svg").read_text()
        assert svg.lstrip().startswith("<svg") and svg.rstrip().endswith("</svg>"), key
        assert svg.count("<path") + svg.count("<image") >= 5, key


def test_new_figures_are_drawn_with_marks(drawn: dict, report: Path) -> None:
    """The platoon, Hellinger and time-space figures are on the page and drew something."""
    charts = {key: inked for key, _, _, _, inked in drawn["charts"]}
    for key in ("platoons", "hellinger", "time_space"):
        assert key in drawn["status"]["drawn"], key
        assert charts[key] >= 2000, (key, charts[key])
    assert {p.name for p in drawn["screenshots"]} >= {f"{k}.browser.png" for k in charts}


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])


def test_pareto_png_has_one_cell_per_scenario_and_tolerance(report: Path, smoke_lake: Path) -> None:
    """Count the grid's coloured cells in the PNG against the pareto() rows of each verdict."""
    with connect(smoke_lake) as con:
        verdicts = con.execute(
            "select pareto_efficient, count(*) from pareto() where run = 'smoke' group by 1"
        ).fetchall()
    expected = {True: 0, False: 0, None: 0}
    expected.update(dict(verdicts))
    pixels = np.asarray(Image.open(report / "figures" / "pareto.png").convert("RGB"), dtype=int)
    colors = dict(zip(PARETO_SCALE.domain, PARETO_SCALE.range, strict=True))
    for verdict, name in ((True, "Pareto-efficient"), (False, "not Pareto-efficient"),
                          (None, "not judged")):  # fmt: skip
        mask = np.abs(pixels - _rgb(colors[name])).sum(axis=2) <= 6
        labels, n = ndimage.label(mask)
        sizes = np.bincount(labels.ravel())[1:]
        cells = int((sizes > 3000).sum())  # grid cells; the legend's swatch is far smaller
        assert cells == expected[verdict], (name, cells, expected[verdict])


def test_report_over_a_lake_without_training_says_what_is_missing(
    smoke_lake: Path, tmp_path: Path
) -> None:
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake, ignore=shutil.ignore_patterns("catalog.duckdb*"))
    for f in committed_files(lake, "episodes"):  # withdrawn through the Delta log
        if f.phase in ("train", "eval"):
            retract_episode(lake, f.run, f.phase, f.scenario, f.episode)
    run_cli("ringlake", "catalog", "--lake", str(lake))
    result = run_cli("viz", "report", "--lake", str(lake), "--out", str(tmp_path / "out"))
    assert "missing: reward: phase train" in result.stdout
    assert "missing: pareto: phase eval" in result.stdout
    index = tmp_path / "out" / "smoke" / "index.html"
    page = index.read_text()
    assert "Not drawn" in page and "no committed train episodes" in page
    seen = open_report(index, tmp_path / "chromium")
    errors, requests = problems(seen["events"])
    assert seen["state"] == "done" and errors == [] and requests == []


def test_thinning_keeps_every_nth_point_and_says_so() -> None:
    import polars as pl

    from viz.report.style import thin

    small = pl.DataFrame({"x": range(10)})
    assert thin(small, 10) == (small, "")
    drawn, note = thin(pl.DataFrame({"x": range(45_001)}), 20_000)
    assert drawn["x"].to_list() == list(range(0, 45_001, 3))
    assert note == " Points drawn: one in 3 of 45,001."


def test_pareto_names_each_axis_once(report: Path) -> None:
    """The panels share their axes: each title is drawn once, not once per tolerance."""
    import re

    svg = (report / "figures" / "pareto.svg").read_text()
    texts = re.findall(r"<text[^>]*>([^<]*)</text>", svg)  # what is drawn as text
    assert texts.count("density [veh/mile/lane]") == 1
    assert texts.count("tolerance window τ") == 1
    assert not [t for t in texts if "AV share" in t]  # the x labels say "50 % AV" instead
    assert texts.count("τ = 0 %") == 1 and texts.count("75 % AV") == 6


def test_lane_change_histogram_has_a_quantitative_count_axis(report: Path) -> None:
    spec = json.loads((report / "figures" / "lane_changes.vl.json").read_text())
    x = spec["spec"]["encoding"]["x"]
    assert x["type"] == "quantitative" and "x2" in spec["spec"]["encoding"]


def test_time_space_raster_puts_a_vehicle_where_it_drove() -> None:
    """One vehicle at 20 m/s on a 1000 m ring: its pixels lie on pos = 20 t mod 1000."""
    from viz.report.figures_dynamics import SPEED_LEVELS, raster

    t = np.arange(1.0, 201.0)
    pos = (20.0 * t) % 1000.0
    image = raster(t, pos, np.full_like(t, 20.0), t_range=(0.0, 200.0), ring_m=1000.0,
                   step_s=1.0, v_max=40.0, size=(400, 250))  # fmt: skip
    index = np.asarray(image)
    assert set(np.unique(index)) == {0, round(20 / 40 * (SPEED_LEVELS - 1)) + 1}
    rows, cols = np.nonzero(index)
    assert len(np.unique(cols)) == 400  # every time column has the vehicle
    t_px = (cols + 0.5) * 200.0 / 400
    expected = (20.0 * t_px) % 1000.0
    drawn_m = (249 - rows + 0.5) * 1000.0 / 250
    error = np.abs((drawn_m - expected + 500.0) % 1000.0 - 500.0)
    assert error.max() <= 20.0 * 0.5 + 4.0 + 1e-9  # [m] half a time pixel of travel + a row


def test_report_draws_single_class_rings_of_the_idm_run(smoke_lake: Path, tmp_path: Path) -> None:
    """`--idm-run`: the IDM figure draws every single-class cell the benchmark checks."""
    from queries.game.headline import benchmark

    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake, ignore=shutil.ignore_patterns("catalog.duckdb*"))
    profile = tmp_path / "idm.toml"
    profile.write_text(
        'name = "idm"\ndescription = "single-class rings"\n'
        'scenarios = ["d25_av0", "d55_av0", "d25_av100", "d55_av100"]\nphases = ["baseline"]\n'
        "[sim]\nsim_s = 250.0\n[eval]\nepisodes = 1\n"
    )
    run_cli("ringlake", "collect", "--profile", str(profile), "--lake", str(lake), "--workers", "1")
    out = tmp_path / "out"
    run_cli("viz", "report", "--lake", str(lake), "--run", "smoke", "--idm-run", "idm",
            "--out", str(out))  # fmt: skip
    assert (out / "smoke" / "figures" / "idm_error.vl.json").exists()  # the error per ring
    spec = json.loads((out / "smoke" / "figures" / "idm.vl.json").read_text())
    sources = [row.get("source") for rows in spec["datasets"].values() for row in rows]
    with connect(lake) as con:
        points = benchmark(con, "smoke", idm_run="idm").idm_points
    for cls in ("HV", "AV"):
        expected = points.filter(points["cls"] == cls).height
        assert expected > 0
        assert sources.count(f"{cls}-only ring (run idm)") == expected, cls
    bad = run_cli("viz", "report", "--lake", str(lake), "--run", "smoke", "--idm-run", "nope",
                  "--out", str(tmp_path / "bad"), check=False)  # fmt: skip
    assert bad.returncode == 2 and "--idm-run 'nope'" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_time_space_draws_the_chosen_episode_beside_its_twin(
    smoke_lake: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    run_cli("viz", "report", "--lake", str(smoke_lake), "--run", "smoke",
            "--episode", "d25_av50/1", "--out", str(out))  # fmt: skip
    spec = json.loads((out / "smoke" / "figures" / "time_space.vl.json").read_text())
    panels = [row for rows in spec["datasets"].values() for row in rows if "url" in row]
    with connect(smoke_lake) as con:
        lanes = con.execute("select profile -> '$.ring.lanes' from runs where run = 'smoke'")
        lanes = int(lanes.fetchone()[0])
    # each lane of the eval episode and of its no-control twin (the same seed: baseline 1)
    assert sorted({p["series"] for p in panels}) == ["DRL control (episode 1)",
                                                    "no control (episode 1)"]  # fmt: skip
    assert len(panels) == 2 * lanes
    for p in panels:
        assert p["url"].startswith("data:image/png;base64,")
    bad = run_cli("viz", "report", "--lake", str(smoke_lake), "--run", "smoke", "--episode",
                  "d25_av50/9", "--out", str(tmp_path / "bad"), check=False)  # fmt: skip
    assert bad.returncode == 2 and "--episode d25_av50/9" in bad.stderr
    assert not (tmp_path / "bad").exists()


# ---------------------------------------------------------------------------------------------
# The honest top of the report on a hand-built lake whose verdicts are known by construction


def _rewarded(steps: dict[float, list[dict]]) -> dict[float, list[dict]]:
    """The same steps with every AV acting (action 0) and rewarded its speed [m/s] each step."""
    return {
        t: [v | ({"action": 0, "reward": v["speed_mps"]} if v["cls"] == "AV" else {}) for v in vs]
        for t, vs in steps.items()
    }


@pytest.fixture(scope="module")
def honest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """d40_av50 settles and its DQN loses to keep; d70_av50's eval episode never settles and its
    DQN beats keep and random. AV reward per episode (two AVs, t = 100..130 s, 1 m/s outside the
    window 100-119 s): DQN 20·2·9.75 + 11·2·1 = 412, keep 422, random 382 in d40_av50."""
    from test_queries_handbuilt import RING_M, RUN, HandLake, _profile, _settled_episode

    from lake.writer import write_run

    root = tmp_path_factory.mktemp("honest") / "lake"
    hand = HandLake.__new__(HandLake)
    hand.root, hand.ring_m = root, RING_M
    profile = _profile(RING_M)
    profile["vehicles"] |= {"hv_max_speed_mps": [17.5, 25.0], "av_max_speed_mps": [21.0, 30.0]}
    write_run(root, RUN, profile)
    for phase, scenario, seed, av_mps, spread in (
        ("eval", "d40_av50", 1, 9.75, True),
        ("keep", "d40_av50", 1, 10.0, True),
        ("random", "d40_av50", 1, 9.0, True),
        ("eval", "d70_av50", 2, 10.0, False),
        ("keep", "d70_av50", 2, 9.0, False),
        ("random", "d70_av50", 2, 8.0, False),
    ):
        hand.episode(
            phase, scenario, 0, _rewarded(_settled_episode(av_mps, 10.0, spread)), seed=seed
        )
    for scenario, seed in (("d40_av50", 1), ("d70_av50", 2)):
        hand.episode("baseline", scenario, 0, _settled_episode(10.0, 10.0), seed=seed)
    hand.connect().close()  # the catalog, with every relation
    return root


def test_report_of_a_failed_training_says_so_in_red_first(honest: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_cli("viz", "report", "--lake", str(honest), "--out", str(out))
    index = out / "hand" / "index.html"
    page = Page(tmp_path / "chromium")
    try:
        page.send("Page.navigate", url=index.resolve().as_uri())
        deadline = time.monotonic() + BROWSER_TIMEOUT_S
        while (
            page.evaluate("document.body ? document.body.dataset.rendered || null : null") is None
        ):
            assert time.monotonic() < deadline, "the report did not finish drawing"
            time.sleep(0.2)
        seen = page.evaluate(
            """(() => {
                 const first = document.querySelector('h1').nextElementSibling;
                 const line = first.querySelector('.policy-line');
                 const rows = Array.from(first.querySelectorAll('tbody tr')).map(
                   tr => [getComputedStyle(tr).color,
                          ...Array.from(tr.cells).map(td => td.innerText)]);
                 const pareto = document.querySelector('.pareto-line');
                 const tau = Array.from(document.querySelectorAll('table.headline tr')).map(
                   tr => Array.from(tr.cells).map(td => td.innerText));
                 return {id: first.id, line: line.innerText, color: getComputedStyle(line).color,
                         rows: rows, pareto: pareto.innerText, tau: tau};
               })()"""
        )
    finally:
        page.close()
    # the first thing under the title: the failed training, in red words
    assert seen["id"] == "policy-check"
    assert seen["line"].startswith("FAILED: training: the DQN's AVs earn no more reward")
    assert "d40_av50" in seen["line"] and seen["color"] == "rgb(214, 39, 40)"
    rows = {r[1]: r for r in seen["rows"]}  # per scenario: the rewards and the differences
    # DQN, keep, random, seek (none in this lake), DQN - keep, DQN - random, DQN - seek
    assert rows["d40_av50"][3:10] == ["412", "422", "382", "—", "-10", "30", "—"]
    assert rows["d70_av50"][3:10] == ["422", "382", "342", "—", "40", "80", "—"]
    # no AV changed lane: all of DQN - keep is the other AVs'
    assert rows["d40_av50"][10] == "—" and rows["d40_av50"][11].endswith("; -10")
    # the Pareto verdict covers both scenarios: d70_av50 is not judged, so no τ is given
    assert seen["pareto"].startswith("Pareto verdict over all 2 mixed-traffic scenarios")
    assert "not established" in seen["pareto"]
    assert "d70_av50: none of its 1 eval episodes reached equilibrium" in seen["pareto"]
    both = next(r for r in seen["tau"] if r and r[0].startswith("smallest τ: both classes"))
    assert both[1] == "- (not established)"


def test_lambda_on_a_bound_is_flagged_beside_its_loss_curve(honest: Path) -> None:
    import dataclasses

    from queries.game.fit import fit_lambda
    from queries.game.model import default_game
    from viz.report import headline_html
    from viz.report.context import Context
    from viz.report.figures_game import lambda_loss
    from viz.report.headline import WARN_STYLE

    game = default_game()
    r1, r2 = (a.ravel() for a in np.meshgrid(np.arange(1.0, 41.0), np.arange(1.0, 41.0)))
    at_one = game.solve(r1, r2, 1.0)
    fit = fit_lambda(game, r1, r2, at_one.u_hv_mps + 0.5, at_one.u_av_mps)  # λ* = 1 by design
    with connect(honest) as con:
        ctx = Context(con, "hand")
        ctx.benchmark = dataclasses.replace(ctx.benchmark, fit=fit)  # the cached benchmark
        _, page = headline_html(ctx)
        figure = lambda_loss(ctx)
    words = f"λ* = {fit.lam:.4f}, on the bound: the fit did not find an interior minimum"
    flag = f"<p class='lambda-flag' style='{WARN_STYLE}'>{words} (λ = 1 of [0, 1])."
    assert flag in page and "loss curve L(λ) [(m/s)^2]" in page
    spec = figure.chart.to_dict()
    assert spec["title"]["text"] == f"{words} (λ = 1 of [0, 1])"
    assert figure.caption.startswith(f"{words} (λ = 1 of [0, 1]). The loss L(λ) [(m/s)^2]")
    assert "L(λ) [(m/s)^2]" in figure.caption
    assert spec["layer"][0]["encoding"]["y"]["title"] == "loss L(λ) [(m/s)^2]"

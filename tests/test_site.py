"""`sbdata site build`: the static site from the committed results, catalogue and scenarios.

The site is built once, in a fresh process (so what it imports is its own), with one dataset "installed" in a
private Minari root: a small stand-in with the real layout, so that a card plots its episodes (and says that the
copy differs from the lock). A crawler checks that every page, link, anchor and image of every page resolves; a
real Chromium (Debian's, driven by Playwright; nothing is downloaded) sorts and filters a leaderboard, follows a
row to an entry, a dataset card and a figure, compares two configurations, and finds no console error, both
over http:// and from file://. Without chromium the browser test fails in CI (CI=true) and is skipped elsewhere.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
import warnings
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EVAL = ROOT / "eval"
INSTALLED = "sbdata/sb1-summer/schedule-v3"  # the dataset the stand-in copy is installed as
BUILD_SCRIPT = """
import json, sys, time
clock = time.perf_counter()
from sbdata.site.build import build
summary = build(sys.argv[1])
summary["process_s"] = time.perf_counter() - clock
summary["modules"] = sorted(m for m in sys.modules if m.startswith("sbdata"))
print(json.dumps(summary))
"""


def install_stand_in(root: Path, dataset_id: str, episodes: int = 3) -> None:
    """A small Minari dataset under `root` with `dataset_id`, the sbdata layout and made-up numbers."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    from sbdata.datasets.generate import INFO_FIELDS

    os.environ["MINARI_DATASETS_PATH"] = str(root)
    rng = np.random.default_rng(0)
    t = np.arange(289)
    buffers = []
    for i in range(episodes):
        infos = {k: np.zeros(289) for k in INFO_FIELDS}
        infos["water_setpoint_k"] = np.where((t > 72) & (t < 228), 350.0, 315.0) - 3 * i
        infos["air_setpoint_k"] = np.where((t > 72) & (t < 228), 292.0, 285.0)
        infos["mean_zone_temp_k"] = 294.0 + np.sin(t / 46.0) + 0.1 * rng.standard_normal(289)
        infos["min_zone_temp_k"] = infos["mean_zone_temp_k"] - 1.5
        infos["max_zone_temp_k"] = infos["mean_zone_temp_k"] + 1.5
        infos["outside_temp_k"] = 290.65 - 2.5 * np.cos(2 * np.pi * t / 288)
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=1000 + i,
                observations=rng.standard_normal((289, 53)).astype(np.float32),
                actions=rng.uniform(-1, 1, (288, 2)).astype(np.float32),
                rewards=list(rng.standard_normal(288)),
                terminations=[False] * 288,
                truncations=[False] * 287 + [True],
                infos=infos,
            )
        )
    with warnings.catch_warnings():  # no env spec: this stand-in is never stepped
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            observation_space=gym.spaces.Box(-np.inf, np.inf, (53,), np.float32),
            action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
            algorithm_name="stand-in",
            author="tests",
            author_email="tests@example.org",
            code_permalink="https://example.org",
            description="a stand-in for the test of the site",
        )


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(site folder, the build's summary): built by `sbdata.site.build.build` in a fresh process."""
    minari_root = tmp_path_factory.mktemp("minari")
    before = os.environ.get("MINARI_DATASETS_PATH")
    try:
        install_stand_in(minari_root, INSTALLED)
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before
    out = tmp_path_factory.mktemp("site") / "site"
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root), "PYTHONPATH": str(ROOT)}
    env.pop("SBDATA_CATALOGUE", None)  # the repository's catalogue
    done = subprocess.run(
        [sys.executable, "-c", BUILD_SCRIPT, str(out)], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return out, json.loads(done.stdout.strip().splitlines()[-1])


class Links(HTMLParser):
    """The ids, links (href) and images (src) of a page."""

    def __init__(self):
        super().__init__()
        self.ids, self.hrefs, self.srcs = set(), [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("href"):
            self.hrefs.append(attrs["href"])
        if tag == "link" and attrs.get("href"):  # a stylesheet or icon: loaded with the page
            self.srcs.append(attrs["href"])
        if tag in ("img", "script") and attrs.get("src"):
            self.srcs.append(attrs["src"])


def parse(path: Path) -> Links:
    links = Links()
    links.feed(path.read_text(encoding="utf-8"))
    return links


def test_the_build_is_quick_complete_and_imports_no_trainer(built):
    out, summary = built
    assert summary["process_s"] < 60, summary
    assert not [m for m in summary["modules"] if m.startswith("sbdata.train")]  # the site imports no trainer
    studies = len(list(EVAL.glob("*/leaderboard.json")))  # every committed leaderboard (5 with eval/summer-short)
    from sbdata.scenarios import SCENARIOS
    from sbdata.shipped import shipped

    recipes = len(list(shipped("datasets").glob("*/*.toml")))  # the shipped catalogue, wherever a test points it
    counts = (summary["studies"], summary["datasets"], summary["scenarios"])
    assert studies >= 5 and counts == (studies, recipes, len(SCENARIOS))  # every one has its page
    assert summary["datasets_plotted"] == 1  # the stand-in: the only dataset installed in the build's Minari root


def test_every_entry_dataset_and_scenario_has_its_page(built):
    from sbdata.datasets import catalogue
    from sbdata.scenarios import SCENARIOS

    out, _ = built
    for board_path in sorted(EVAL.glob("*/leaderboard.json")):
        study = board_path.parent.name
        board = json.loads(board_path.read_text())
        page = out / "studies" / study / "index.html"
        links = parse(page).hrefs
        entry_pages = {h.partition("#")[0] for h in links if h.startswith("entries/")} - {""}
        entry_pages = {h for h in entry_pages if h.endswith(".html")}
        assert len(entry_pages) == len(board["entries"]), study  # one page per entry, each linked from its row
        records = {p.name for p in (EVAL / study / "records").glob("*.json")}
        copied = {p.name for p in (out / "studies" / study / "records").glob("*.json")}
        assert copied == records, study  # every record is linked from its entry's page
    for recipe in catalogue():
        _, scenario, name = recipe.id.split("/")
        card = out / "datasets" / scenario / f"{name}.html"
        assert recipe.id in card.read_text(), recipe.id
    for name in SCENARIOS:
        assert (out / "scenarios" / f"{name}.html").exists()
    widened = "For the action box water 310–365 K, air 280–300 K: <code>sbdata/data/floor/sb1-winter-04370289a8f5.json"
    assert widened in (out / "scenarios" / "sb1-winter.html").read_text()  # eval/residual's box, by its bounds
    for name in ("sb1-realistic-winter-days", "sb1-realistic-winter-week"):  # beside the fitted network's tables
        page = (out / "scenarios" / f"{name}.html").read_text()
        assert "zone_modes=0" in page
        assert "the projected model (zone_model=&quot;projected&quot;: 2 modes a zone" in page
    card = (out / "datasets" / "sb1-summer" / "schedule-v3.html").read_text()
    assert "schedule-v3.png" in card and "differs from its lock" in card  # the stand-in is plotted, and named
    missing = (out / "datasets" / "sb1-winter" / "schedule-v4.html").read_text()
    assert "sbdata datasets generate sbdata/sb1-winter/schedule-v4" in missing and "Not installed" in missing


def test_every_link_anchor_and_image_resolves(built):
    """A crawler over the built files: every relative link and image of every page points at a file (an anchor
    at an id of its page), every PNG is one, nothing is loaded from the network (the documents' few links out
    are for the reader), and every page is reachable from the front page."""
    out, _ = built
    pages = sorted(out.rglob("*.html"))
    parsed = {p: parse(p) for p in pages}
    broken, external, reached = [], set(), {out / "index.html"}
    for page, links in parsed.items():
        for link in links.hrefs + links.srcs:
            parts = urlsplit(link)
            if parts.scheme in ("http", "https", "mailto"):
                assert link not in links.srcs, f"{page}: loads {link} from the network"
                external.add(link)  # a link in a rendered document, followed only by a reader
                continue
            assert not parts.scheme and not parts.netloc, f"{page}: {link} is not relative"
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if not target.is_file() or out.resolve() not in target.parents:
                broken.append(f"{page.relative_to(out)} -> {link}")
                continue
            if parts.fragment and target.suffix == ".html" and parts.fragment not in parsed[target].ids:
                if "=" not in parts.fragment:  # "#scenario=..." sets the filters, it names no element
                    broken.append(f"{page.relative_to(out)} -> {link} (no such id)")
            if link in links.srcs or target.suffix in (".png", ".svg"):
                head = target.read_bytes()[:8]
                if target.suffix == ".png":
                    assert head == b"\x89PNG\r\n\x1a\n", target
            reached.add(target)
    assert not broken, "\n".join(broken[:20])
    assert all(p.suffix == ".html" for p in parsed) and len(external) < 10, external
    orphans = [p.relative_to(out) for p in pages if p.resolve() not in {r.resolve() for r in reached}]
    assert not orphans, orphans


def test_bad_output_folders_get_one_line_errors_and_a_failed_build_leaves_the_old_site(tmp_path, monkeypatch, capsys):
    from sbdata import cli
    from sbdata.site import build as site_build

    afile = tmp_path / "a-file"
    afile.write_text("x")
    with pytest.raises(SystemExit) as exc:
        cli.main(["site", "build", str(afile)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is a file" in err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds other files"):
        site_build.build(foreign)
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(ValueError, match="cannot write beside it"):
            site_build.build(locked / "site")
    old = tmp_path / "old"
    old.mkdir()
    (old / site_build.MARKER).write_text("{}")
    (old / "index.html").write_text("the previous site")

    def broken(site, repo):
        (site.root / "index.html").write_text("half")
        raise RuntimeError("a build that fails half way")

    monkeypatch.setattr(site_build, "_build_into", broken)
    with pytest.raises(RuntimeError):
        site_build.build(old)
    assert (old / "index.html").read_text() == "the previous site"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "foreign", "old"] + (
        [] if os.geteuid() == 0 else ["locked"]
    )


def chromium() -> str:
    """The system chromium, or a failure (CI) or skip (elsewhere) saying how to get it."""
    path = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        path, why = None, "playwright is not installed: pip install -e '.[test]'"
    else:
        why = "chromium is not installed: apt-get install chromium (Debian's package; .ci/run installs it)"
    if path is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the browser test cannot run in CI: {why}")
        pytest.skip(why)
    return path


@pytest.fixture(scope="module")
def server(built):
    from functools import partial
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(Quiet, directory=str(built[0])))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


def tour(out: Path) -> list[str]:
    """The pages the browser visits: all but the entry pages and dataset cards (the crawler checks their links),
    and of those, the first entry of each study and the first card of each scenario's datasets."""
    pages = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.html"))
    kept, seen = [], set()
    for path in pages:
        kind = path.rsplit("/", 1)[0] if "/entries/" in path or path.startswith("datasets/sb1") else path
        if kind not in seen:
            seen.add(kind)
            kept.append(path)
    return kept


def column_values(page, table: str, header: str) -> list[float | None]:
    return page.evaluate(
        """([table, header]) => {
            const t = document.querySelector(table);
            const i = Array.from(t.tHead.rows[0].cells).findIndex(c => c.textContent.trim().startsWith(header));
            return Array.from(t.tBodies[0].rows).filter(r => !r.hidden).map(r => {
                const v = r.cells[i].getAttribute("data-value");
                return v === "" ? null : parseFloat(v);
            });
        }""",
        [table, header],
    )


def test_the_site_in_a_real_browser(built, server):
    from playwright.sync_api import sync_playwright

    executable = chromium()
    out, _ = built
    board = json.loads((EVAL / "converged" / "leaderboard.json").read_text())
    clock = time.perf_counter()
    problems = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, headless=True, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.on("console", lambda m: problems.append(f"console: {m.text} {m.location}") if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
        page.on(  # a load the next navigation cuts short is not a failure; a missing file is a 404 below
            "requestfailed",
            lambda r: problems.append(f"request failed: {r.url} {r.failure}") if "ABORTED" not in r.failure else None,
        )
        page.on("response", lambda r: problems.append(f"HTTP {r.status}: {r.url}") if r.status >= 400 else None)

        page.goto(f"{server}/studies/converged/index.html")
        table = "#board-converged"
        header = page.locator(f"{table} th", has_text="cost $")
        header.locator("button").click()
        costs = column_values(page, table, "cost $")
        assert header.get_attribute("aria-sort") == "ascending"
        assert None not in costs and costs == sorted(costs) and len(costs) == len(board["entries"])
        header.locator("button").click()
        assert column_values(page, table, "cost $") == sorted(costs, reverse=True)

        page.select_option("form.filters select[name=scenario]", "sb1-winter")
        winter = [e for e in board["entries"] if e["scenario"] == "sb1-winter"]
        assert page.locator(f"{table} tbody tr:visible").count() == len(winter)
        page.select_option("form.filters select[name=method]", "sac")
        rows = page.locator(f"{table} tbody tr:visible")
        sac = [e for e in winter if e["method"] == "sac"]
        assert rows.count() == len(sac) == 2
        assert {rows.nth(i).get_attribute("data-mix") for i in range(rows.count())} == {e["mix"] for e in sac}
        assert page.locator("form.filters .count").inner_text() == f"2 of {len(board['entries'])} rows"

        row = page.locator(f"{table} tbody tr:visible[data-mix='schedule:1440']")
        row.locator("a", has_text="page").click()  # the row's entry page, its records and curves
        page.wait_for_load_state()
        assert page.title().startswith("sac schedule:1440 on sb1-winter")
        assert page.locator("a[href^='../records/']").count() == 5  # its five seeds' records
        page.locator("a", has_text="sbdata/sb1-winter/").first.click()  # a dataset the entry used: its card
        page.wait_for_load_state()
        assert page.title().startswith("sbdata/sb1-winter/") and page.locator("h2", has_text="Install").count() == 1

        page.goto(f"{server}/datasets/index.html#status=installed")
        assert page.locator("#datasets tbody tr:visible").count() == 1
        page.locator("#datasets tbody tr:visible a").click()
        page.wait_for_load_state()
        assert page.title().startswith(INSTALLED)
        image = page.locator("figure img").first
        image.scroll_into_view_if_needed()
        page.wait_for_function("img => img.complete && img.naturalWidth > 0", arg=image.element_handle())
        with page.expect_navigation() as nav:
            page.locator("figure a").first.click()  # the figure itself
        assert nav.value.headers["content-type"] == "image/png"

        page.goto(f"{server}/studies/converged/index.html#aggregates")
        poi = board["aggregates"]["probability_of_improvement"]
        pair = poi["pairs"][0]
        page.select_option(".poi-picker select[name=x]", pair["x"])
        page.select_option(".poi-picker select[name=y]", pair["y"])
        i, j = poi["labels"].index(pair["x"]), poi["labels"].index(pair["y"])
        text = page.locator(".poi-picker output").inner_text()
        assert f"= {poi['estimates'][i][j]:.2f}" in text and "95% CI" in text

        for path in tour(out):  # every kind of page, for console errors and failed loads
            page.goto(f"{server}/{path}")
        visited = len(tour(out))

        page.goto((out / "studies" / "converged" / "index.html").as_uri())  # from disk, no server
        page.locator("#board-converged th", has_text="score").locator("button").click()
        scores = column_values(page, table, "score")
        numbers = [s for s in scores if s is not None]
        assert numbers == sorted(numbers) and len(numbers) == sum("total_cost_usd" in e for e in board["entries"])
        assert scores[len(numbers) :] == [None] * (len(scores) - len(numbers))  # baselines (no score) last
        figure = page.locator("#figures ~ .gallery img").first
        figure.scroll_into_view_if_needed()
        page.wait_for_function("img => img.complete && img.naturalWidth > 0", arg=figure.element_handle())
        browser.close()
    assert not problems, problems[:20]
    assert visited > 30
    assert time.perf_counter() - clock < 60

"""The catalogue in a real browser, as a person uses it: ``distillhub site --serve`` on a free loopback port, headless
Chromium (Debian's ``chromium``, which .ci/run installs) driven by Playwright. They skip, saying why, where either
is missing.

A dead link or a broken picture anywhere on the site fails :func:`test_every_page_link_and_picture_resolves`;
:func:`test_the_crawl_catches_a_broken_link_and_a_broken_picture` proves the crawl would see them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urldefrag, urljoin, urlsplit

import pytest

try:
    from clitools import ROOT
except ImportError:  # run from the project root as a package
    from tests.clitools import ROOT

CHROMIUM = os.environ.get("DISTILLHUB_CHROMIUM", "/usr/bin/chromium")
sync_api = pytest.importorskip("playwright.sync_api", reason="needs playwright (pip install 'distillhub[test]')")
if not Path(CHROMIUM).is_file():
    pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install chromium chromium-driver (or set DISTILLHUB_CHROMIUM)",
                allow_module_level=True)


# ---------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[tuple[str, Path]]:
    """``distillhub site --serve --port 0 -o DIR`` in a subprocess (its URL read from its output); stopped at teardown."""
    out = tmp_path_factory.mktemp("served") / "site"
    env = {**os.environ, "DISTILLHUB_CACHE": str(tmp_path_factory.mktemp("cache")), "PYTHONUNBUFFERED": "1"}
    env.pop("DISTILLHUB_INDEX", None)
    log = (tmp_path_factory.mktemp("log") / "server.log").open("w")
    proc = subprocess.Popen([sys.executable, "-m", "distillhub", "site", "--serve", "--port", "0", "-o", str(out),
                             "--results", str(ROOT / "eval" / "results")],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        url = None
        assert proc.stdout is not None
        for line in proc.stdout:  # "built ...", then "serving DIR at http://127.0.0.1:PORT/ (Ctrl-C stops)"
            if line.startswith("serving "):
                url = line.split(" at ", 1)[1].split()[0]
                break
        assert url is not None and url.startswith("http://127.0.0.1:"), f"the server did not start (rc {proc.poll()})"
        yield url, out
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


@pytest.fixture(scope="module")
def browser() -> Iterator:
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser, served):
    url, _ = served
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    origin = url.rstrip("/")
    context.grant_permissions(["clipboard-read", "clipboard-write"], origin=origin)
    p = context.new_page()
    errors: list[str] = []
    p.on("pageerror", lambda exc: errors.append(str(exc)))
    p.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    p.on("response", lambda r: errors.append(f"HTTP {r.status}: {r.url}") if r.status >= 400 else None)
    yield p
    context.close()
    assert errors == [], errors  # no script error and nothing failed to load on any page the test opened


# ---------------------------------------------------------------------------------------------- the crawl
# every picture decoded at once, in one page: resolves to the URLs of those that did not load or have no pixels
_DECODE = """urls => Promise.all(urls.map(u => new Promise(done => {
    const img = new Image();
    img.onload = () => done(img.naturalWidth > 0 ? null : u);
    img.onerror = () => done(u);
    img.src = u;
}))).then(r => r.filter(Boolean))"""


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str]] = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if key in ("href", "src") and value is not None and tag in ("a", "img", "link", "script"):
                self.refs.append((tag, value))


def crawl(page, start: str, *, follow: bool = True) -> tuple[list[str], set[str]]:
    """Fetch every page reachable from ``start`` on its origin (only ``start`` without ``follow``) through the
    browser's network stack: every page, link, script and stylesheet must answer 200; then every picture is
    loaded and decoded in the browser (natural width above 0). Returns the problems found and the pages visited."""
    origin = "{0.scheme}://{0.netloc}".format(urlsplit(start))
    queue, pages, problems = [start], set(), []
    resources: dict[str, str] = {}  # url -> the first page that uses it
    images: dict[str, str] = {}
    while queue:
        url = queue.pop()
        if url in pages:
            continue
        pages.add(url)
        response = page.request.get(url)
        if response.status != 200:
            problems.append(f"{url}: HTTP {response.status}")
            continue
        parser = _Refs()
        parser.feed(response.text())
        for tag, ref in parser.refs:
            target = urldefrag(urljoin(url, ref))[0].split("?", 1)[0]
            if not target.startswith(origin):
                continue  # upstream URLs of the cards: links out, never loaded by the page
            if tag == "a" and target.endswith((".html", "/")) and follow:
                queue.append(target)
            elif tag == "img":
                images.setdefault(target, url)
            elif target not in pages:
                resources.setdefault(target, url)
    for target, used_on in resources.items():
        status = page.request.get(target).status
        if status != 200:
            problems.append(f"{used_on}: {target}: HTTP {status}")
    page.goto(start, wait_until="load")
    for broken in page.evaluate(_DECODE, list(images)):
        problems.append(f"{images[broken]}: the picture {broken} did not load")
    return problems, pages


def test_every_page_link_and_picture_resolves(page, served):
    url, out = served
    problems, pages = crawl(page, url + "index.html")
    assert problems == []
    assert len(pages) == len(list(out.rglob("*.html")))  # every page is reachable from the index


def test_the_crawl_catches_a_broken_link_and_a_broken_picture(browser, served, tmp_path):
    from distillhub.site import site_server

    copy = tmp_path / "site"
    shutil.copytree(served[1], copy)
    target = copy / "datasets/distillhub/cartpole-2d-k3.html"
    target.write_text(target.read_text().replace(
        "</main>", '<a href="../../no-such-page.html">dead</a><img src="missing.png" alt="broken"></main>'))
    server = site_server(copy, port=0, log=False)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    context = browser.new_context()
    try:
        base = f"http://127.0.0.1:{server.server_address[1]}/"
        problems, _ = crawl(context.new_page(), base + "datasets/distillhub/cartpole-2d-k3.html", follow=False)
    finally:
        context.close()
        server.shutdown()
        server.server_close()
    assert any("no-such-page.html: HTTP 404" in p for p in problems), problems
    assert any("the picture " + base + "datasets/distillhub/missing.png did not load" in p for p in problems), problems
    assert len(problems) == 2, problems


# ---------------------------------------------------------------------------------------------- as a person uses it
def test_filter_by_family_open_a_dataset_and_copy_its_pull_command(page, served, tmp_path):
    from distillhub.registry.index import load_index

    url, _ = served
    index = load_index()
    page.goto(url + "index.html")
    rows = page.locator("#catalogue tbody tr")
    assert rows.count() == len(index)
    assert page.locator("#filters").is_visible()  # shown by the script
    page.screenshot(path=str(tmp_path / "index.png"), full_page=True)

    page.select_option("#filter-family", "mujoco")
    mujoco = sum(1 for e in index.values() if e.card.meta["task"].get("family") == "mujoco"
                 or e.card.meta["task"].get("name") in {"reacher", "inverteddoublependulum"})
    visible = page.locator("#catalogue tbody tr:visible")
    assert visible.count() == mujoco and page.locator("#filter-count").text_content() == f"showing {mujoco} of {len(index)}"
    assert set(visible.evaluate_all("rows => rows.map(r => r.dataset.family)")) == {"mujoco"}
    assert "family=mujoco" in page.url  # the filter is in the address, to share or reload
    page.fill("#filter-q", "hopper")
    assert page.locator("#catalogue tbody tr:visible").count() == 2

    page.click("#filter-reset")
    page.locator("#catalogue thead th:nth-child(5) button").click()  # sort by k, ascending
    ks = page.locator("#catalogue tbody tr td:nth-child(5)").all_text_contents()
    assert [int(k) for k in ks] == sorted(int(k) for k in ks)

    page.select_option("#filter-family", "cartpole")
    page.click("text=distillhub/cartpole-2d-k3")
    page.wait_for_load_state("load")
    assert page.url.endswith("/datasets/distillhub/cartpole-2d-k3.html")
    assert page.locator("h1").text_content() == "distillhub/cartpole-2d-k3"
    assert page.evaluate("document.getElementById('preview-img').naturalWidth") > 0

    page.click("button[data-copy-target='cmd-pull']")
    page.wait_for_selector("button[data-copy-target='cmd-pull'][data-copied]")
    copied = page.get_attribute("button[data-copy-target='cmd-pull']", "data-copied")
    assert copied == "distillhub pull distillhub/cartpole-2d-k3" == page.get_attribute("body", "data-copied")
    if page.get_attribute("button[data-copy-target='cmd-pull']", "data-copy-method") == "clipboard":
        assert page.evaluate("navigator.clipboard.readText()") == copied
    page.screenshot(path=str(tmp_path / "dataset.png"), full_page=True)
    for shot in ("index.png", "dataset.png"):
        assert (tmp_path / shot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_index_is_complete_with_javascript_off(browser, served):
    from distillhub.registry.index import load_index

    context = browser.new_context(java_script_enabled=False)
    try:
        p = context.new_page()
        p.goto(served[0] + "index.html")
        assert p.locator("#catalogue tbody tr:visible").count() == len(load_index())
        assert not p.locator("#filters").is_visible()
        p.goto(served[0] + "datasets/distillhub/hopper-k64.html")
        assert p.locator("pre#cmd-pull").text_content() == "distillhub pull distillhub/hopper-k64"
        assert not p.locator("button.copy").first.is_visible()  # no dead buttons without the script
    finally:
        context.close()


@pytest.mark.parametrize("path", ["index.html", "datasets/distillhub/hopper-k64.html", "datasets/rl2sl/ant-k64.html",
                                  "tables/table4.html"])
def test_axe_finds_no_accessibility_violations(page, served, path):
    """axe-core (the copy the axe-playwright-python package ships) run in the page: WCAG 2 A and AA rules."""
    axe = pytest.importorskip("axe_playwright_python.sync_playwright", reason="needs axe-playwright-python (test extra)")
    page.goto(served[0] + path)
    results = axe.Axe().run(page, options={"runOnly": {"type": "tag", "values": ["wcag2a", "wcag2aa", "wcag21aa"]}})
    violations = results.response["violations"]
    assert violations == [], [(v["id"], v["help"], [n["target"] for n in v["nodes"]][:3]) for v in violations]

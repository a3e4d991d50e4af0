"""The documentation site as a reader sees it: built with ``-W``, served on localhost, opened in Chromium.

The site is built with ``python -m sphinx -W --keep-going -b html docs OUT`` into a temporary
folder (or ``$FTS_GYM_DOCS_OUT``, e.g. ``docs/_build/html`` to keep it), or, with
``$FTS_GYM_DOCS_SITE``, taken as already built by that command (CI builds it once, as a step of
its own that fails on any warning, and keeps it with the screenshots in ``docs/_build/html``), served by
``http.server`` in a thread and opened in headless Chromium (Debian's ``chromium`` driven by
playwright). The index and every task page must show all their images (``naturalWidth > 0``),
link only to local pages that exist, and hold no Sphinx error or warning marker; every task page
has its GIF and a figure. Screenshots of the index and one task page are saved into
``OUT/screenshots`` and their paths printed.

Skipped when sphinx, its extensions, playwright or chromium is missing (the ``docs`` extra and
``apt-get install chromium``).
"""

from __future__ import annotations

import functools
import http.server
import os
import re
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from html.parser import HTMLParser
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urljoin, urlsplit

import pytest

from fts_gym.envs.registry import tasks

pytest.importorskip("sphinx")
pytest.importorskip("furo")
pytest.importorskip("myst_parser")
pytest.importorskip("sphinxarg")
pytest.importorskip("sphinx-mathjax-offline")
playwright_sync = pytest.importorskip("playwright.sync_api")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
#: Text and classes docutils and Sphinx put on a page for a markup error or warning.
ERROR_MARKERS = ("System Message:", "Unknown directive type", "Unknown interpreted text role")
ERROR_CLASSES = ".system-message, .problematic"
#: Wording about how the project came about, which no page may hold.
HISTORY_WORDING = re.compile(r"\bsession \d|\bthis[ ]session\b|\bissue \d|\bturn \d", re.IGNORECASE)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")


@contextmanager
def serve(directory: Path) -> Iterator[str]:
    """Serve ``directory`` on a free localhost port; yields the base URL."""

    class QuietHandler(http.server.SimpleHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:
            pass

    handler = functools.partial(QuietHandler, directory=str(directory))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


@contextmanager
def browser_page() -> Iterator[Any]:
    """A headless Chromium page (1280 x 900)."""
    with playwright_sync.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield browser.new_page(viewport={"width": 1280, "height": 900})
        finally:
            browser.close()


def local_target(href: str, page_url: str, base: str, root: Path) -> Path | None:
    """The file under ``root`` that a link to the served site points to; ``None`` for other sites."""
    url = urljoin(page_url, href)
    if not url.startswith(base):
        return None
    path = unquote(urlsplit(url).path)[len(urlsplit(base).path) :]
    target = root / path
    return target / "index.html" if path == "" or path.endswith("/") else target


#: Loads every image (lazy ones too) and returns the sources of those that show nothing.
BROKEN_IMAGES_JS = """async () => {
    const images = Array.from(document.images);
    await Promise.all(images.map(i => { i.loading = 'eager'; return i.decode().catch(() => null); }));
    return images.filter(i => !i.complete || i.naturalWidth === 0).map(i => i.getAttribute('src'));
}"""


#: Waits for MathJax and returns how many formulas the page has and how many MathJax typeset.
MATH_JS = """async () => {
    if (window.MathJax && MathJax.startup && MathJax.startup.promise) { await MathJax.startup.promise; }
    return [document.querySelectorAll('span.math, div.math').length, document.querySelectorAll('mjx-container').length];
}"""


def page_problems(page: Any, url: str, base: str, root: Path) -> list[str]:
    """Everything wrong with the page at ``url`` as a reader sees it (empty: nothing)."""
    response = page.goto(url, wait_until="load")
    if response is None or response.status != 200:
        return [f"{url}: HTTP {None if response is None else response.status}"]
    problems = [f"{url}: image shows nothing: {src}" for src in page.evaluate(BROKEN_IMAGES_JS)]
    for href in page.eval_on_selector_all("a[href]", "links => links.map(a => a.getAttribute('href'))"):
        target = local_target(href, url, base, root)
        if target is not None and not target.is_file():
            problems.append(f"{url}: broken link {href}")
    formulas, typeset = page.evaluate(MATH_JS)
    if formulas and not typeset:
        problems.append(f"{url}: {formulas} formulas, none typeset by MathJax")
    text = page.inner_text("body")
    problems += [f"{url}: page contains {marker!r}" for marker in ERROR_MARKERS if marker in text]
    problems += [
        f"{url}: error element {n}"
        for n in page.eval_on_selector_all(ERROR_CLASSES, "es => es.map(e => e.className)")
    ]
    return problems


class _Text(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []

    def handle_data(self, data: str) -> None:
        self.parts.append(data)


def history_wording(root: Path) -> list[str]:
    """Every phrase of the built pages' text that tells how the project came about."""
    found = []
    for html in sorted(root.rglob("*.html")):
        parser = _Text()
        parser.feed(html.read_text(encoding="utf-8"))
        text = " ".join("".join(parser.parts).split())
        found += [
            f"{html.relative_to(root)}: ...{text[max(0, m.start() - 40) : m.end() + 20]}..."
            for m in HISTORY_WORDING.finditer(text)
        ]
    return found


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.hrefs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "a":
            self.hrefs += [v for k, v in attrs if k == "href" and v]


def broken_links_in_files(root: Path) -> list[str]:
    """Links of every built page to a local file that does not exist."""
    broken = []
    base = "http://site/"
    for html in sorted(root.rglob("*.html")):
        parser = _Links()
        parser.feed(html.read_text(encoding="utf-8"))
        page_url = urljoin(base, html.relative_to(root).as_posix())
        for href in parser.hrefs:
            target = local_target(href, page_url, base, root)
            if target is not None and not target.is_file():
                broken.append(f"{html.relative_to(root)}: {href}")
    return broken


def test_checks_catch_a_broken_page(tmp_path: Path) -> None:
    """The checks themselves: a missing image, a broken link and a docutils error are all reported."""
    (tmp_path / "ok.html").write_text("<p>fine</p>", encoding="utf-8")
    (tmp_path / "bad.html").write_text(
        '<a href="ok.html">ok</a> <a href="missing.html#x">gone</a> <a href="https://example.org/">out</a>'
        '<img src="nothing.png"><div class="system-message"><p>System Message: WARNING/2</p></div>',
        encoding="utf-8",
    )
    with serve(tmp_path) as base, browser_page() as page:
        problems = page_problems(page, base + "bad.html", base, tmp_path)
        assert page_problems(page, base + "ok.html", base, tmp_path) == []
    assert any("image shows nothing: nothing.png" in p for p in problems)
    assert any("broken link missing.html#x" in p for p in problems)
    assert not any("example.org" in p or "ok.html" in p.split(": ", 1)[1] for p in problems)
    assert any("System Message:" in p for p in problems) and any("error element" in p for p in problems)
    assert broken_links_in_files(tmp_path) == ["bad.html: missing.html#x"]
    (tmp_path / "ok.html").write_text(
        "<p>As " + "issue" + " 12 asked, in this " + "session.</p>", encoding="utf-8"
    )
    assert len(history_wording(tmp_path)) == 2


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site built with ``-W --keep-going``; fails on any warning (or ``$FTS_GYM_DOCS_SITE``, built so)."""
    built = os.environ.get("FTS_GYM_DOCS_SITE")
    if built:
        assert (Path(built) / "index.html").is_file(), f"FTS_GYM_DOCS_SITE={built!r} holds no built site"
        return Path(built)
    out = Path(os.environ.get("FTS_GYM_DOCS_OUT") or tmp_path_factory.mktemp("docs") / "html")
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"sphinx failed:\n{result.stdout[-5000:]}\n{result.stderr[-5000:]}"
    assert "WARNING" not in result.stderr and "ERROR" not in result.stderr, result.stderr[-5000:]
    return out


def task_pages(site: Path) -> list[Path]:
    pages = [site / "generated" / "tasks" / f"{record.short_name}.html" for record in tasks()]
    missing = [p for p in pages if not p.is_file()]
    assert not missing, f"no page for {missing}"
    return pages


def test_site_pages_render_in_chromium(site: Path) -> None:
    pages = [site / "index.html", *task_pages(site)]
    shots = site / "screenshots"
    shots.mkdir(exist_ok=True)
    problems: list[str] = []
    with serve(site) as base, browser_page() as page:
        for path in pages:
            url = base + path.relative_to(site).as_posix()
            problems += page_problems(page, url, base, site)
            if path.parent.name == "tasks":
                sources = page.eval_on_selector_all("img", "imgs => imgs.map(i => i.getAttribute('src'))")
                names = {s.rsplit("/", 1)[-1] for s in sources}
                for media in (f"{path.stem}.gif", f"{path.stem}-expert.png"):
                    if media not in names:
                        problems.append(
                            f"{url}: no {media} (run `python docs/generate_task_media.py --missing`)"
                        )
            if path == pages[0] or path == pages[1]:
                shot = shots / f"{path.stem}.png"
                page.screenshot(path=str(shot), full_page=True)
                print(f"screenshot: {shot}")
    assert problems == []


def test_site_has_no_broken_local_links(site: Path) -> None:
    assert broken_links_in_files(site) == []


def test_site_tells_no_history(site: Path) -> None:
    assert history_wording(site) == []

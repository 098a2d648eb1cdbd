"""The report in a real browser (issue 14 item 3): headless Chromium loads the page, and

* every image decodes: in Python (each base64 PNG opened with PIL, its size that of the
  ``<img>``'s width/height attributes) and in the browser (``naturalWidth > 0`` after load);
* every table-of-contents anchor resolves to an element of the page;
* the page logs no console error and raises no script or resource error;
* a screenshot of the top of the page is kept (``tmp_path``; copied to ``$THROTTLECTL_ARTIFACTS``
  when set, as CI does).

Chromium absent: skipped with the reason, unless ``THROTTLECTL_REQUIRE_BROWSER=1`` (set by
``.ci/run``, which installs Debian's ``chromium`` when missing): then a failure.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess

import pytest

CHECK_SCRIPT = """
<script>
window.__errors = [];
window.addEventListener("error", function (e) {
  window.__errors.push(String(e.message || (e.target && e.target.tagName) || "error"));
}, true);
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                .map(function (i) { return i.alt; });
  var links = Array.prototype.slice.call(document.querySelectorAll('nav a[href^="#"]'));
  var dangling = links.filter(function (a) {
    return !document.getElementById(a.getAttribute("href").slice(1)); })
    .map(function (a) { return a.getAttribute("href"); });
  var out = document.createElement("pre");
  out.id = "browser-check";
  out.textContent = JSON.stringify({images: imgs.length, undecoded: bad, anchors: links.length,
                                    dangling: dangling, errors: window.__errors});
  document.body.appendChild(out);
});
</script>
"""


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    if exe is None:
        if os.environ.get("THROTTLECTL_REQUIRE_BROWSER") == "1":
            pytest.fail("THROTTLECTL_REQUIRE_BROWSER=1 but no chromium on PATH")
        pytest.skip("headless Chromium not installed (Debian: apt-get install chromium; "
                    ".ci/run installs it)")
    return exe


@pytest.fixture(scope="module")
def page_dir(tmp_path_factory):
    from throttlectl.reporting.report import build_report

    out = tmp_path_factory.mktemp("browser") / "rep"
    return build_report("genta_ex31_1_si", out, strategies=["none", "notch_auto", "zv_auto"],
                        sweep_rpm=[1500.0], executor="serial", robustness_samples=4)


def _run(exe, *args, timeout=180):
    return subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu",
                           "--hide-scrollbars", "--enable-logging=stderr", "--v=0", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_every_embedded_image_decodes_at_its_stated_size(page_dir):
    from PIL import Image

    page = (page_dir / "index.html").read_text()
    imgs = re.findall(r'<img alt="[^"]*" width="(\d+)" height="(\d+)" '
                      r'src="data:image/png;base64,([^"]+)"', page)
    assert len(imgs) == page.count("<img") >= 10
    for w, h, data in imgs:
        with Image.open(io.BytesIO(base64.b64decode(data, validate=True))) as im:
            im.load()  # decodes the whole image, not only the header
            assert im.format == "PNG" and im.size == (int(w), int(h))
            assert im.size[0] > 200 and im.size[1] > 100


def test_the_page_in_chromium(browser, page_dir, tmp_path):
    page = (page_dir / "index.html").read_text()
    checked = tmp_path / "checked.html"
    checked.write_text(page.replace("</body>", CHECK_SCRIPT + "</body>"))
    proc = _run(browser, "--virtual-time-budget=10000", "--dump-dom", checked.as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    found = re.search(r'<pre id="browser-check">(.*?)</pre>', proc.stdout, re.S)
    assert found, "the check script did not run: " + proc.stderr[-2000:]
    result = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert result["images"] == page.count("<img") and result["undecoded"] == []
    assert result["anchors"] == len(re.findall(r'<nav[\s\S]*?</nav>', page)[0].split("<a ")) - 1
    assert result["anchors"] >= 12 and result["dangling"] == []
    assert result["errors"] == []
    assert [line for line in proc.stderr.splitlines() if "CONSOLE" in line] == []
    # the page itself (no check script): no console message at all (it has no script)
    plain = _run(browser, "--virtual-time-budget=10000", "--dump-dom",
                 (page_dir / "index.html").as_uri())
    console = [line for line in plain.stderr.splitlines() if "CONSOLE" in line]
    assert plain.returncode == 0 and console == []


def test_screenshot_of_the_top_of_the_page(browser, page_dir, tmp_path):
    from PIL import Image

    shot = tmp_path / "report_top.png"
    proc = _run(browser, "--window-size=1280,1600", f"--screenshot={shot}",
                (page_dir / "index.html").as_uri())
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    with Image.open(shot) as im:
        im.load()
        assert im.size == (1280, 1600)
        # not a blank page: the title, the table of contents and text darken part of it
        grey = im.convert("L")
        dark = sum(grey.histogram()[:128])
        assert dark > 0.002 * im.size[0] * im.size[1]
    artefacts = os.environ.get("THROTTLECTL_ARTIFACTS")
    if artefacts:
        os.makedirs(artefacts, exist_ok=True)
        shutil.copy(shot, os.path.join(artefacts, shot.name))

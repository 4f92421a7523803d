"""The report as a person sees it: rendered in headless Chromium (Debian's ``chromium``).

Every <img> must decode with a non-zero size, the page must make no network request (Chromium's
own net log, requests initiated by the page), and a screenshot must show something. A control
page with remote references proves that the network check catches them. Skips only where no
Chromium exists (``.ci/run`` installs it with apt where apt exists).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         # nothing may leave the machine even if something tried
         "--host-resolver-rules=MAP * ~NOTFOUND")

#: Appended to a copy of the page: after load, write each image's decoded size and the
#: resources the page fetched into the DOM, where --dump-dom shows them.
PROBE = """<script>window.addEventListener('load', function () {
  var out = [];
  for (var i = 0; i < document.images.length; i++) {
    var m = document.images[i];
    out.push([m.complete, m.naturalWidth, m.naturalHeight]);
  }
  var res = performance.getEntriesByType('resource').map(function (e) { return e.name; });
  var p = document.createElement('pre'); p.id = 'probe';
  p.textContent = JSON.stringify({images: out, resources: res});
  document.body.appendChild(p);
});</script>"""


def _browser() -> str:
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name) or (name if Path(name).is_file() else None)
        if path:
            return path
    pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; .ci/run installs it)")


def _chromium(tmp: Path, page: Path, *extra: str) -> tuple[str, list[str]]:
    """Run Chromium on ``page``; returns (stdout, URLs of the page's own network requests)."""
    netlog = tmp / f"net_{page.stem}_{len(list(tmp.glob('net_*')))}.json"
    profile = tmp / f"profile_{netlog.stem}"
    cmd = [_browser(), *FLAGS, f"--user-data-dir={profile}", f"--log-net-log={netlog}", *extra,
           page.resolve().as_uri()]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    log = json.loads(netlog.read_text(encoding="utf-8"))
    types = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    # URL requests the page initiated (Chromium's own background requests have the initiator
    # "not an origin"); a file:// page has the opaque origin "null"
    page_requests = [e["params"]["url"] for e in log["events"]
                     if types.get(e["type"]) == "URL_REQUEST_START_JOB"
                     and e.get("params", {}).get("url")
                     and e["params"].get("initiator") != "not an origin"]
    return res.stdout, page_requests


def _probe(tmp: Path, html: str, name: str) -> tuple[dict, list[str]]:
    page = tmp / f"{name}.html"
    page.write_text(html.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    dom, requests = _chromium(tmp, page, "--virtual-time-budget=10000", "--dump-dom")
    m = re.search(r'<pre id="probe">([^<]*)</pre>', dom)
    assert m, "the probe did not run (page not loaded?)"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&")), requests


def test_every_figure_decodes_and_no_network(built_report, tmp_path):
    out, _ = built_report
    html = (out / "report.html").read_text(encoding="utf-8")
    n_img = html.count("<img ")
    assert n_img >= 7
    probe, requests = _probe(tmp_path, html, "report_probe")
    assert len(probe["images"]) == n_img
    for i, (complete, w, h) in enumerate(probe["images"]):
        assert complete and w > 0 and h > 0, f"image {i} did not decode: {w}x{h}"
    assert probe["resources"] == []
    assert requests == []


def test_screenshot_shows_the_page(built_report, tmp_path):
    import matplotlib.image as mpimg

    out, _ = built_report
    shot = tmp_path / "report.png"
    _chromium(tmp_path, out / "report.html", "--window-size=1280,2400", f"--screenshot={shot}")
    assert shot.read_bytes()[:4] == b"\x89PNG"
    img = mpimg.imread(shot)
    assert img.shape[:2] == (2400, 1280)
    # not a blank page: text, tables and figures make the pixels vary
    assert float(np.std(img[..., :3])) > 0.05


def test_network_check_catches_remote_references(tmp_path):
    _browser()
    html = ('<!DOCTYPE html><html><body><img src="http://127.0.0.1:9/x.png">'
            '<link rel="stylesheet" href="https://cdn.example.invalid/a.css"></body></html>')
    _, requests = _probe(tmp_path, html, "control")
    assert "http://127.0.0.1:9/x.png" in requests
    assert any(u.startswith("https://cdn.example.invalid/") for u in requests)

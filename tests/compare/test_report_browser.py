"""The HTML report of the smoke run in a real headless browser (Debian's Chromium driven by Playwright).

What a reader's browser does with report.html, which the Markdown tests cannot see: every figure (inlined
as a data: URL) decodes, the page raises no script or console error, and the page opens with the Verdict
whose first block is a table (the verdict at a glance). The test prints what the browser saw.
"""
from pathlib import Path

import pytest


CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

# what the page shows, read in the page: images, and the elements that follow the title
PAGE_FACTS = """() => {
  const imgs = [...document.images].map(i => ({complete: i.complete, width: i.naturalWidth}));
  const h1 = document.querySelector('h1');
  const next = h1 ? h1.nextElementSibling : null;
  const verdict = [...document.querySelectorAll('h2')].find(h => h.textContent.trim() === 'Verdict');
  const first = verdict ? verdict.nextElementSibling : null;
  return {imgs, h1: h1 && h1.textContent, next_tag: next && next.tagName,
          next_text: next && next.textContent.slice(0, 60), verdict: !!verdict,
          verdict_first_tag: first && first.tagName, verdict_first_text: first && first.textContent.slice(0, 60)};
}"""


@pytest.fixture(scope="module")
def report_html(smoke_report) -> Path:
    """report.html of the smoke run (the session's smoke_report, which test_pipeline_smoke also reads)."""
    return smoke_report.with_suffix(".html")


@pytest.mark.slow
@pytest.mark.xdist_group("smoke_report")
def test_the_html_report_loads_every_image_without_errors_and_opens_with_the_verdict_table(report_html):
    try:
        from playwright import sync_api
    except ImportError:
        pytest.fail("Playwright is not installed in the venv: .venv/bin/python -m pip install playwright")
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install chromium (the browser test drives Debian's Chromium)")
    console, errors = [], []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page()
            page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(report_html.resolve().as_uri(), wait_until="load")
            facts = page.evaluate(PAGE_FACTS)
        finally:
            browser.close()
    imgs = facts["imgs"]
    print(f"browser: {report_html.name}: {len(imgs)} images, loaded "
          f"{sum(i['complete'] and i['width'] > 0 for i in imgs)}, natural widths {[i['width'] for i in imgs]}")
    print(f"browser: console messages {console or 'none'}; page errors {errors or 'none'}")
    print(f"browser: after <h1>{facts['h1']}</h1> comes <{facts['next_tag']}> {facts['next_text']!r}; the Verdict "
          f"section opens with <{facts['verdict_first_tag']}> {facts['verdict_first_text']!r}")
    assert len(imgs) == 8, f"expected the report's 8 figures, the page has {len(imgs)} images"
    assert all(i["complete"] and i["width"] > 0 for i in imgs), f"images that did not load: {imgs}"
    assert not [m for m in console if m.startswith("error")], f"console errors: {console}"
    assert not errors, f"page errors: {errors}"
    # the verdict at a glance is the first thing a reader sees: Verdict heading right after the title, table first
    layout = []
    if not (facts["next_tag"] == "H2" and (facts["next_text"] or "").strip() == "Verdict"):
        layout.append(f"the first element after the title is <{facts['next_tag']}> {facts['next_text']!r}, "
                      "not the Verdict heading")
    if facts["verdict_first_tag"] != "TABLE":
        layout.append(f"the Verdict section opens with <{facts['verdict_first_tag']}>, not with a table")
    assert not layout, "; ".join(layout)

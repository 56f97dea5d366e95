"""Opens a chanmix report page in headless Debian chromium (selenium) and
prints what a reader would see, as JSON: the figures with their rendered
size and element count, the rows of the claims table, the console errors,
and how much of a screenshot is not white.

usage: check_report_browser.py REPORT.html SHOT.png
"""
import json
import sys

from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service

page, shot = sys.argv[1], sys.argv[2]
opts = Options()
opts.binary_location = "/usr/bin/chromium"
for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1200,900"):
    opts.add_argument(a)
opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
drv = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
try:
    drv.get("file://" + page)
    figures = drv.execute_script(
        """return Array.from(document.querySelectorAll('figure')).map(f => {
             const s = f.querySelector('svg');
             if (!s) return {id: f.id, width: 0, height: 0, elements: 0};
             const b = s.getBoundingClientRect();
             return {id: f.id, width: b.width, height: b.height,
                     elements: s.querySelectorAll('*').length};
           });"""
    )
    rows = drv.execute_script("return document.querySelectorAll('#claims tbody tr').length;")
    errors = [l for l in drv.get_log("browser") if l.get("level") == "SEVERE"]
    drv.save_screenshot(shot)
finally:
    drv.quit()

im = Image.open(shot).convert("RGB")
w, h = im.size
colours = im.getcolors(maxcolors=w * h)
non_white = sum(n for n, rgb in colours if rgb != (255, 255, 255)) / float(w * h)
print(json.dumps({
    "figures": figures,
    "claim_rows": rows,
    "console_errors": errors,
    "screenshot_size": [w, h],
    "screenshot_non_white": non_white,
    "screenshot_colours": len(colours),
}))

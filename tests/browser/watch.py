"""Opens the report `pipeline watch` serves in headless Chromium, over the
DevTools protocol, and waits without ever reloading it until its text
shows WANT: the page must follow the bench on its own.

    watch.py URL WANT TIMEOUT_S

Prints `loaded` once the page (and its event stream) is up, then one JSON
line: whether WANT was shown, after how many seconds, how the shown page
was last navigated (`reload` when its own script reloaded it) and its
text. Chromium is Debian's, as for the report's other browser tests.
"""

import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

import websocket  # websocket-client, installed by scripts/test

url, want, timeout = sys.argv[1], sys.argv[2], float(sys.argv[3])
chromium = shutil.which("chromium") or "/usr/bin/chromium"
profile = tempfile.mkdtemp()
log = tempfile.NamedTemporaryFile(mode="w+", suffix=".log")
browser = subprocess.Popen(
    [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--remote-debugging-port=0",
        f"--user-data-dir={profile}",
        url,
    ],
    stdout=subprocess.DEVNULL,
    stderr=log,
)


def deadline_passed(start, seconds):
    return time.monotonic() - start > seconds


def devtools_port():
    start = time.monotonic()
    while not deadline_passed(start, 30):
        log.seek(0)
        m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", log.read())
        if m:
            return int(m.group(1))
        time.sleep(0.05)
    raise SystemExit("Chromium did not open its DevTools port")


def page_socket(port):
    start = time.monotonic()
    while not deadline_passed(start, 30):
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as r:
            pages = [t for t in json.load(r) if t["type"] == "page"]
        if pages:
            return websocket.create_connection(pages[0]["webSocketDebuggerUrl"], timeout=30)
        time.sleep(0.05)
    raise SystemExit("no page in Chromium")


calls = iter(range(1, 1 << 30))


def evaluate(ws, expression):
    n = next(calls)
    ws.send(json.dumps({"id": n, "method": "Runtime.evaluate",
                        "params": {"expression": expression, "returnByValue": True}}))
    while True:
        reply = json.loads(ws.recv())
        if reply.get("id") == n:
            return reply.get("result", {}).get("result", {}).get("value")


STATE = """JSON.stringify({
  ready: document.readyState,
  text: document.body ? document.body.innerText : '',
  navigation: (performance.getEntriesByType('navigation')[0] || {}).type || ''
})"""

try:
    ws = page_socket(devtools_port())
    start = time.monotonic()
    state = {}
    while not deadline_passed(start, 60):
        state = json.loads(evaluate(ws, STATE) or "{}")
        if state.get("ready") == "complete":
            break
        time.sleep(0.05)
    print("loaded", flush=True)
    start, shown = time.monotonic(), False
    while not deadline_passed(start, timeout):
        state = json.loads(evaluate(ws, STATE) or "{}")
        if want in state.get("text", ""):
            shown = True
            break
        time.sleep(0.1)
    print(json.dumps({
        "shown": shown,
        "seconds": time.monotonic() - start,
        "navigation": state.get("navigation", ""),
        "text": state.get("text", ""),
    }), flush=True)
finally:
    browser.kill()
    browser.wait()
    shutil.rmtree(profile, ignore_errors=True)

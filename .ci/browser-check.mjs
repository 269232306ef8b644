// The playground in headless Chromium against a running tiptrack (see .ci/browser-checks):
// loads /, runs one example of every endpoint (by keyboard: Ctrl+Enter in the editor), checks
// that the plot (an SVG with marks, drawn on a canvas with ink) and the metrics appear and that
// the console stays clean; a bad request shows its JSON pointer; the page fits 1280x800 and a
// narrow window. Screenshots go to target/browser-artifacts/.
//
// Usage: node browser-check.mjs BASE_URL ARTIFACT_DIR (NODE_PATH holds playwright-core).
import { createRequire } from "node:module";
import { mkdtempSync, mkdirSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

const require = createRequire(import.meta.url);
const { chromium } = require("playwright-core");

const [base, artifacts] = process.argv.slice(2);
mkdirSync(artifacts, { recursive: true });
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
// One example per endpoint; where the first by name is slow, a quicker one.
const PREFERRED = {
  "feedforward/robustness": "feedforward-robustness-arm-30deg.json",
  "receptance/design": "receptance-design-test1.json",
  "crane/compare": "crane-compare-test1-circle-8s.json",
};
const RUN_TIMEOUT = 120_000;

let failures = 0;
function check(ok, what) {
  console.log((ok ? "ok   " : "FAIL ") + what);
  if (!ok) failures++;
}

const profile = mkdtempSync(join(tmpdir(), "tiptrack-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath,
  headless: true,
  viewport: { width: 1280, height: 800 },
  args: [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const page = context.pages()[0] || (await context.newPage());
const consoleErrors = [];
let expectHttpErrors = false;
page.on("console", (m) => {
  if (m.type() !== "error") return;
  // A 4xx answer to the deliberately bad request is logged by Chromium itself; nothing else is allowed.
  if (expectHttpErrors && /Failed to load resource: the server responded with a status of 4\d\d/.test(m.text())) return;
  consoleErrors.push(m.text());
});
page.on("pageerror", (e) => consoleErrors.push("page error: " + e.message));

try {
  await page.goto(base + "/", { waitUntil: "load" });
  await page.waitForFunction(() => document.querySelectorAll("#endpoint option").length > 0);
  const endpoints = await page.$$eval("#endpoint option", (os) => os.map((o) => o.value));
  const examples = await (await fetch(base + "/v1/examples")).json();
  check(endpoints.length >= 12, `the page lists ${endpoints.length} endpoints`);

  for (const endpoint of endpoints) {
    const mine = examples.filter((e) => e.endpoint === endpoint).map((e) => e.name);
    if (mine.length === 0) continue;
    const example = mine.includes(PREFERRED[endpoint]) ? PREFERRED[endpoint] : mine[0];
    const started = Date.now();
    await page.selectOption("#endpoint", endpoint);
    await page.waitForFunction((n) => document.querySelector("#example").value === n, mine[0]);
    await page.selectOption("#example", example);
    // The editor shows the chosen example (not the previous endpoint's, still valid JSON).
    const wanted = JSON.stringify(
      await (await fetch(base + "/v1/examples/" + encodeURIComponent(example))).json(), null, 2);
    await page.waitForFunction((w) => document.querySelector("#editor").value === w, wanted);
    await page.waitForFunction(() => document.querySelector("#syntax").textContent === "Valid JSON.");
    // Keyboard: focus the editor and run with Ctrl+Enter.
    await page.focus("#editor");
    await page.keyboard.press("Control+Enter");
    await page.waitForFunction(
      () => /HTTP \d+/.test(document.querySelector("#status").textContent) && !document.querySelector("#run").disabled,
      null,
      { timeout: RUN_TIMEOUT },
    );
    const status = await page.textContent("#status");
    check(/HTTP 200/.test(status), `${endpoint} (${example}): ${status}`);
    {
      await page.waitForSelector("#plot:not([hidden]) #plot-img", { timeout: 30_000 }).catch(() => {});
      const plot = await page.evaluate(async () => {
        const img = document.querySelector("#plot-img");
        if (!img || !img.src.startsWith("data:image/svg+xml")) return { ok: false, why: "no SVG image" };
        await img.decode().catch(() => {});
        const svg = decodeURIComponent(img.src.slice(img.src.indexOf(",") + 1));
        const doc = new DOMParser().parseFromString(svg, "image/svg+xml");
        const marks = doc.querySelectorAll("path, circle, rect, line").length;
        const parseError = doc.querySelector("parsererror") !== null;
        // Draw it and measure the ink: a blank image has none.
        const c = document.createElement("canvas");
        c.width = img.naturalWidth;
        c.height = img.naturalHeight;
        const g = c.getContext("2d");
        g.drawImage(img, 0, 0);
        const px = g.getImageData(0, 0, c.width, c.height).data;
        let ink = 0;
        for (let i = 0; i < px.length; i += 4) if (px[i] < 200 || px[i + 1] < 200 || px[i + 2] < 200) ink++;
        return { ok: !parseError && marks > 10, marks, parseError, ink: ink / (px.length / 4), w: c.width, h: c.height };
      });
      check(plot.ok && plot.ink > 0.005,
        `${endpoint}: plot ${plot.w}x${plot.h}, ${plot.marks} marks, ${(100 * (plot.ink || 0)).toFixed(2)} % ink${plot.why ? ", " + plot.why : ""}`);
    }
    const rows = await page.$$eval("#metrics:not([hidden]) tbody tr, #compare:not([hidden]) tbody tr", (r) => r.length);
    check(rows > 0, `${endpoint}: ${rows} rows of metrics`);
    if (endpoint === "crane/compare") {
      const methods = await page.$$eval("#compare-table tbody th", (r) => r.map((x) => x.textContent));
      check(methods.includes("plan") && methods.includes("unshaped") && methods.length >= 3,
        `crane/compare: methods side by side: ${methods.join(", ")}`);
    }
    const verdict = await page.$eval("#verdict", (v) => (v.hidden ? null : v.className + ": " + v.textContent));
    if (verdict) console.log("     verdict " + verdict);
    await page.screenshot({ path: join(artifacts, endpoint.replace(/\//g, "-") + ".png"), fullPage: true });
    console.log(`     ${((Date.now() - started) / 1000).toFixed(1)} s`);
  }

  // A bad request: the service's pointer is shown.
  expectHttpErrors = true;
  await page.selectOption("#endpoint", "crane/plan");
  await page.waitForFunction(() => /cable_length/.test(document.querySelector("#editor").value));
  await page.evaluate(() => {
    const e = document.querySelector("#editor");
    const body = JSON.parse(e.value);
    body.crane.cable_length = -1;
    e.value = JSON.stringify(body, null, 2);
    e.dispatchEvent(new Event("input"));
  });
  await page.click("#run");
  await page.waitForSelector("#errors:not([hidden])", { timeout: 30_000 });
  const errors = await page.textContent("#error-list");
  check(errors.includes("/crane/cable_length"), `bad request shows its pointer: ${errors.replace(/\s+/g, " ").slice(0, 160)}`);
  await page.screenshot({ path: join(artifacts, "bad-request.png"), fullPage: true });
  // Broken JSON is caught before sending, at the editor.
  await page.fill("#editor", '{"crane": ');
  const syntax = await page.textContent("#syntax");
  check(/syntax error/i.test(syntax), `broken JSON is flagged: ${syntax}`);
  // The schema check shows a pointer too, before any request.
  await page.fill("#editor", '{"crane": {"cable_length": "long"}}');
  await page.waitForSelector("#schema:not([hidden])");
  await page.waitForFunction(() => /\/crane\/cable_length/.test(document.querySelector("#schema-list").textContent));
  check(true, "the schema check points at /crane/cable_length");
  expectHttpErrors = false;

  // 1280x800: no horizontal scrolling; a narrow window: one column, still no horizontal scrolling.
  for (const [w, h] of [[1280, 800], [420, 860]]) {
    await page.setViewportSize({ width: w, height: h });
    await page.selectOption("#endpoint", "crane/plan");
    await page.waitForFunction(() => /cable_length/.test(document.querySelector("#editor").value));
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    check(overflow <= 1, `${w}x${h}: no horizontal overflow (${overflow} px)`);
    await page.screenshot({ path: join(artifacts, `layout-${w}x${h}.png`), fullPage: false });
  }
  // Every control is reachable by Tab.
  await page.setViewportSize({ width: 1280, height: 800 });
  const reached = new Set();
  await page.focus("#endpoint");
  for (let i = 0; i < 12; i++) {
    reached.add(await page.evaluate(() => document.activeElement && document.activeElement.id));
    await page.keyboard.press("Tab");
  }
  check(["endpoint", "example", "editor", "run"].every((id) => reached.has(id)),
    `Tab reaches ${[...reached].filter(Boolean).join(", ")}`);
} catch (e) {
  check(false, "exception: " + (e && e.stack || e));
} finally {
  check(consoleErrors.length === 0, `console clean${consoleErrors.length ? ": " + consoleErrors.join(" | ") : ""}`);
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(failures === 0 ? "browser checks: all passed" : `browser checks: ${failures} failed`);
process.exit(failures === 0 ? 0 : 1);

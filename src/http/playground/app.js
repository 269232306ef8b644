// tiptrack playground: endpoints from /openapi.json, examples from /v1/examples, requests to /v1/*.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { examples: [], last: null, doc: null };

function setStatus(text, bad) {
  const s = $("status");
  s.textContent = text;
  s.classList.toggle("bad", !!bad);
}

function checkSyntax() {
  const editor = $("editor");
  const out = $("syntax");
  try {
    const value = JSON.parse(editor.value);
    out.textContent = "Valid JSON.";
    out.classList.remove("bad");
    editor.classList.remove("invalid");
    editor.setAttribute("aria-invalid", "false");
    scheduleSchemaCheck(value);
    return true;
  } catch (e) {
    out.textContent = "JSON syntax error: " + e.message;
    out.classList.add("bad");
    editor.classList.add("invalid");
    editor.setAttribute("aria-invalid", "true");
    showSchemaErrors(null);
    return false;
  }
}

// --- Request check against the OpenAPI schema (the subset utoipa writes), before sending. ---

function resolve(schema) {
  let s = schema;
  for (let i = 0; s && s.$ref && i < 32; i++) {
    const name = s.$ref.replace("#/components/schemas/", "");
    s = state.doc && state.doc.components && state.doc.components.schemas[name];
  }
  return s || {};
}

function typeOf(v) {
  if (v === null) return "null";
  if (Array.isArray(v)) return "array";
  if (typeof v === "number") return Number.isInteger(v) ? "integer" : "number";
  return typeof v;
}

function typeMatches(want, v) {
  const t = typeOf(v);
  const list = Array.isArray(want) ? want : [want];
  return list.some((w) => w === t || (w === "number" && t === "integer"));
}

function pointerPart(key) {
  return "/" + String(key).replace(/~/g, "~0").replace(/\//g, "~1");
}

// Errors of `value` against `schema`, as {pointer, detail}, the service's problem+json shape.
function validate(schema, value, pointer, errors, depth) {
  const s = resolve(schema);
  if (depth > 40 || errors.length > 50) return errors;
  for (const sub of s.allOf || []) validate(sub, value, pointer, errors, depth + 1);
  const alternatives = s.oneOf || s.anyOf;
  if (alternatives) {
    const results = alternatives.map((a) => validate(a, value, pointer, [], depth + 1));
    if (!results.some((r) => r.length === 0)) {
      // A tagged variant: report against the alternative whose `kind` matches, if any.
      const tagged = alternatives.findIndex((a) => {
        const p = resolve(a).properties;
        return p && p.kind && value && typeof value === "object" &&
          (resolve(p.kind).enum || []).includes(value.kind);
      });
      if (tagged >= 0) errors.push(...results[tagged]);
      else errors.push({ pointer, detail: "matches none of the " + alternatives.length + " allowed forms" });
    }
  }
  if (s.type && !typeMatches(s.type, value)) {
    errors.push({ pointer, detail: "expected " + [].concat(s.type).join(" or ") + ", found " + typeOf(value) });
    return errors;
  }
  if (s.enum && !s.enum.some((e) => JSON.stringify(e) === JSON.stringify(value))) {
    errors.push({ pointer, detail: "must be one of " + s.enum.map((e) => JSON.stringify(e)).join(", ") });
  }
  if (typeof value === "number") {
    if (typeof s.minimum === "number" && value < s.minimum) errors.push({ pointer, detail: "must be >= " + s.minimum });
    if (typeof s.maximum === "number" && value > s.maximum) errors.push({ pointer, detail: "must be <= " + s.maximum });
  }
  if (Array.isArray(value)) {
    if (typeof s.minItems === "number" && value.length < s.minItems) errors.push({ pointer, detail: "needs at least " + s.minItems + " items" });
    if (typeof s.maxItems === "number" && value.length > s.maxItems) errors.push({ pointer, detail: "takes at most " + s.maxItems + " items" });
    if (s.items) value.forEach((v, i) => validate(s.items, v, pointer + "/" + i, errors, depth + 1));
  } else if (value && typeof value === "object") {
    for (const r of s.required || []) {
      if (!(r in value)) errors.push({ pointer: pointer + pointerPart(r), detail: "is required" });
    }
    const props = s.properties || {};
    for (const [k, v] of Object.entries(value)) {
      if (props[k]) validate(props[k], v, pointer + pointerPart(k), errors, depth + 1);
      else if (s.additionalProperties === false) errors.push({ pointer: pointer + pointerPart(k), detail: "is not a known field" });
      else if (s.additionalProperties && typeof s.additionalProperties === "object") {
        validate(s.additionalProperties, v, pointer + pointerPart(k), errors, depth + 1);
      }
    }
  }
  return errors;
}

function requestSchema(endpoint) {
  const op = state.doc && state.doc.paths["/v1/" + endpoint] && state.doc.paths["/v1/" + endpoint].post;
  const content = op && op.requestBody && op.requestBody.content;
  return content && content["application/json"] && content["application/json"].schema;
}

let schemaTimer = null;
function scheduleSchemaCheck(value) {
  clearTimeout(schemaTimer);
  schemaTimer = setTimeout(() => {
    const schema = requestSchema($("endpoint").value);
    showSchemaErrors(schema ? validate(schema, value, "", [], 0) : null);
  }, 150);
}

function showSchemaErrors(errors) {
  const box = $("schema");
  const list = $("schema-list");
  list.replaceChildren();
  if (!errors) { box.hidden = true; return; }
  box.hidden = false;
  $("schema-summary").textContent = errors.length === 0
    ? "Matches the request schema of the OpenAPI document."
    : errors.length + " difference(s) from the request schema (the service decides; Run sends it anyway):";
  box.classList.toggle("bad", errors.length > 0);
  for (const e of errors.slice(0, 20)) {
    const li = document.createElement("li");
    const code = document.createElement("code");
    code.textContent = e.pointer || "(whole request)";
    li.append(code, " " + e.detail);
    list.append(li);
  }
}

function option(value, text) {
  const o = document.createElement("option");
  o.value = value;
  o.textContent = text;
  return o;
}

async function loadEndpoints() {
  const doc = await (await fetch("/openapi.json")).json();
  state.doc = doc;
  const names = Object.keys(doc.paths || {})
    .filter((p) => p.startsWith("/v1/") && doc.paths[p].post)
    .map((p) => p.slice(4))
    .sort();
  const sel = $("endpoint");
  sel.replaceChildren(...names.map((n) => option(n, "POST /v1/" + n)));
}

async function loadExamples() {
  const res = await fetch("/v1/examples");
  state.examples = res.ok ? await res.json() : [];
}

function fillExamples() {
  const endpoint = $("endpoint").value;
  const list = state.examples.filter((e) => e.endpoint === endpoint);
  const sel = $("example");
  const opts = list.map((e) => option(e.name, e.name.replace(/\.json$/, "")));
  if (opts.length === 0) opts.push(option("", "(no example for this endpoint)"));
  sel.replaceChildren(...opts);
  loadExample();
}

async function loadExample() {
  const name = $("example").value;
  if (!name) {
    $("editor").value = "{}";
    checkSyntax();
    return;
  }
  const res = await fetch("/v1/examples/" + encodeURIComponent(name));
  const text = await res.text();
  try {
    $("editor").value = JSON.stringify(JSON.parse(text), null, 2);
  } catch (_) {
    $("editor").value = text;
  }
  checkSyntax();
}

function clearResult() {
  for (const id of ["errors", "verdict", "metrics", "compare", "plot", "downloads"]) $(id).hidden = true;
  $("error-list").replaceChildren();
  $("metrics-table").tBodies[0].replaceChildren();
  $("compare-table").tHead.replaceChildren();
  $("compare-table").tBodies[0].replaceChildren();
  $("plot-img").removeAttribute("src");
  state.last = null;
}

function showProblem(p) {
  const list = $("error-list");
  const head = document.createElement("li");
  head.textContent = (p.title || "Error") + (p.detail ? ": " + p.detail : "");
  list.append(head);
  for (const e of p.errors || []) {
    const li = document.createElement("li");
    const code = document.createElement("code");
    code.textContent = e.pointer || "(whole request)";
    li.append(code, " " + (e.detail || e.message || JSON.stringify(e)));
    list.append(li);
  }
  $("errors").hidden = false;
}

function formatValue(v) {
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toPrecision(6);
  if (v === null) return "null";
  if (typeof v === "object") return JSON.stringify(v);
  return String(v);
}

// Fields whose value is a verdict: shown green when good, red when not.
const VERDICTS = {
  within_limits: (v) => v === true,
  stable: (v) => v === true,
  verdicts_agree: (v) => v === true,
  status: (v) => v === "met",
};

function addMetricRows(body, prefix, obj, depth) {
  for (const [k, v] of Object.entries(obj)) {
    const key = prefix ? prefix + "." + k : k;
    if (v && typeof v === "object" && !Array.isArray(v)) {
      if (depth < 3) addMetricRows(body, key, v, depth + 1);
      continue;
    }
    // Long series belong in the plot and the CSV, not in the table.
    if (Array.isArray(v) && (v.length > 8 || v.some((x) => x && typeof x === "object"))) continue;
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.scope = "row";
    th.textContent = key;
    const td = document.createElement("td");
    td.textContent = formatValue(v);
    if (typeof v === "number") td.classList.add("num");
    if (VERDICTS[k] && (typeof v === "boolean" || typeof v === "string")) {
      const good = VERDICTS[k](v);
      td.classList.add(good ? "ok" : "bad");
      if (typeof v === "boolean") td.textContent = v ? "yes" : "no";
    }
    tr.append(th, td);
    body.append(tr);
  }
}

// The summary of a response: its `metrics`, else its top-level scalars, plus the metrics of
// each run or method (mpc/simulate, cspr/simulate, crane/compare).
function showMetrics(json) {
  if (!json || typeof json !== "object") return;
  const body = $("metrics-table").tBodies[0];
  if (json.metrics && typeof json.metrics === "object") {
    addMetricRows(body, "", json.metrics, 0);
  } else {
    const scalars = {};
    for (const [k, v] of Object.entries(json)) {
      if (v === null || typeof v !== "object") scalars[k] = v;
    }
    addMetricRows(body, "", scalars, 0);
    if (json.study && typeof json.study === "object") addMetricRows(body, "study", json.study, 1);
  }
  for (const list of ["runs", "methods"]) {
    if (!Array.isArray(json[list]) || list === "methods") continue;
    json[list].forEach((run, i) => {
      if (run && run.metrics) addMetricRows(body, list + "[" + i + "]", run.metrics, 1);
    });
  }
  $("metrics").hidden = body.rows.length === 0;
}

// The verdict headers (Tiptrack-Within-Limits, -Violations, -Warnings), in colour.
function showVerdict(res) {
  const within = res.headers.get("tiptrack-within-limits");
  const box = $("verdict");
  if (within === null) { box.hidden = true; return; }
  const ok = within === "true";
  const violations = res.headers.get("tiptrack-violations");
  const warnings = res.headers.get("tiptrack-warnings");
  let text = ok ? "Within limits" : "Outside limits";
  if (violations) text += ": " + violations;
  const err = res.headers.get("tiptrack-max-tracking-error");
  if (err) text += " · max tracking error " + (1e3 * Number(err)).toPrecision(4) + " mm";
  if (warnings) text += " · warnings: " + warnings;
  box.textContent = text;
  box.className = "verdict " + (ok ? "ok" : "bad");
  box.hidden = false;
}

// crane/compare: one row per method, the thesis's table columns in millimetres.
const COMPARE_COLUMNS = [
  ["method", (m) => m.method],
  ["delay (s)", (m) => m.delay],
  ["RMS tracking x (mm)", (m) => 1e3 * m.metrics.rms_tracking_error_xy[0]],
  ["RMS tracking y (mm)", (m) => 1e3 * m.metrics.rms_tracking_error_xy[1]],
  ["max tracking (mm)", (m) => 1e3 * m.metrics.max_tracking_error],
  ["RMS contour (mm)", (m) => 1e3 * m.metrics.rms_contour_error],
  ["max contour (mm)", (m) => 1e3 * m.metrics.max_contour_error],
  ["residual swing (mm)", (m) => 1e3 * m.metrics.residual_swing],
  ["within limits", (m) => m.metrics.within_limits],
];

function showCompare(json) {
  if (!json || !Array.isArray(json.methods)) return;
  const table = $("compare-table");
  const head = document.createElement("tr");
  for (const [name] of COMPARE_COLUMNS) {
    const th = document.createElement("th");
    th.scope = "col";
    th.textContent = name;
    head.append(th);
  }
  table.tHead.append(head);
  const best = Math.min(...json.methods.map((m) => m.metrics.rms_contour_error));
  for (const m of json.methods) {
    const tr = document.createElement("tr");
    for (const [name, get] of COMPARE_COLUMNS) {
      const cell = document.createElement(name === "method" ? "th" : "td");
      if (name === "method") cell.scope = "row";
      let v;
      try { v = get(m); } catch (_) { v = null; }
      cell.textContent = typeof v === "boolean" ? (v ? "yes" : "no") : formatValue(v);
      if (typeof v === "number") cell.classList.add("num");
      if (typeof v === "boolean") cell.classList.add(v ? "ok" : "bad");
      if (name === "RMS contour (mm)" && m.metrics.rms_contour_error === best) cell.classList.add("best");
      tr.append(cell);
    }
    table.tBodies[0].append(tr);
  }
  $("compare").hidden = false;
}

async function post(format, extra) {
  const url = "/v1/" + $("endpoint").value + (format ? "?format=" + format + (extra || "") : "");
  return fetch(url, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: $("editor").value,
  });
}

async function run() {
  if (!checkSyntax()) {
    $("editor").focus();
    return;
  }
  clearResult();
  const button = $("run");
  button.disabled = true;
  setStatus("Running…");
  const started = performance.now();
  try {
    const res = await post();
    const text = await res.text();
    const ms = Math.round(performance.now() - started);
    let json = null;
    try { json = JSON.parse(text); } catch (_) { /* not JSON */ }
    if (!res.ok) {
      setStatus("HTTP " + res.status + " after " + ms + " ms.", true);
      if (json) showProblem(json); else showProblem({ title: "HTTP " + res.status, detail: text });
      return;
    }
    setStatus("HTTP " + res.status + " in " + ms + " ms.");
    state.last = { endpoint: $("endpoint").value, json: text };
    showVerdict(res);
    showMetrics(json);
    showCompare(json);
    $("downloads").hidden = false;
    const svg = await post("svg");
    if (svg.ok && (svg.headers.get("content-type") || "").startsWith("image/svg+xml")) {
      const svgText = await svg.text();
      state.last.svg = svgText;
      $("plot-img").src = "data:image/svg+xml;charset=utf-8," + encodeURIComponent(svgText);
      $("plot").hidden = false;
    }
  } catch (e) {
    setStatus("Request failed: " + e.message, true);
  } finally {
    button.disabled = false;
  }
}

function save(text, type, ext) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(new Blob([text], { type }));
  a.download = state.last.endpoint.replace(/\//g, "-") + "." + ext;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

async function download(format, columns) {
  if (!state.last) return;
  if (format === "json") return save(state.last.json, "application/json", "json");
  if (format === "svg" && state.last.svg) return save(state.last.svg, "image/svg+xml", "svg");
  const res = await post(format, columns ? "&columns=" + columns : "");
  const text = await res.text();
  if (!res.ok) {
    setStatus("No " + format.toUpperCase() + (columns ? " (" + columns + " columns)" : "") +
      " for this endpoint (HTTP " + res.status + ").", true);
    return;
  }
  save(text, (res.headers.get("content-type") || "text/plain").split(";")[0], columns ? columns + "." + format : format);
}

function reformat() {
  if (!checkSyntax()) return;
  $("editor").value = JSON.stringify(JSON.parse($("editor").value), null, 2);
}

async function init() {
  $("endpoint").addEventListener("change", () => { clearResult(); fillExamples(); });
  $("example").addEventListener("change", loadExample);
  $("editor").addEventListener("input", checkSyntax);
  $("editor").addEventListener("keydown", (e) => {
    if (e.key === "Enter" && (e.ctrlKey || e.metaKey)) { e.preventDefault(); run(); }
  });
  $("run").addEventListener("click", run);
  $("format-json").addEventListener("click", reformat);
  $("dl-json").addEventListener("click", () => download("json"));
  $("dl-csv").addEventListener("click", () => download("csv"));
  $("dl-csv-command").addEventListener("click", () => download("csv", "command"));
  $("dl-svg").addEventListener("click", () => download("svg"));
  try {
    await Promise.all([loadEndpoints(), loadExamples()]);
    fillExamples();
  } catch (e) {
    setStatus("Could not load the API description: " + e.message, true);
  }
}

document.addEventListener("DOMContentLoaded", init);

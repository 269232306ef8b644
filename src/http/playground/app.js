// tiptrack playground: endpoints from /openapi.json, examples from /v1/examples, requests to /v1/*.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { examples: [], last: null };

function setStatus(text, bad) {
  const s = $("status");
  s.textContent = text;
  s.classList.toggle("bad", !!bad);
}

function checkSyntax() {
  const editor = $("editor");
  const out = $("syntax");
  try {
    JSON.parse(editor.value);
    out.textContent = "Valid JSON.";
    out.classList.remove("bad");
    editor.classList.remove("invalid");
    editor.setAttribute("aria-invalid", "false");
    return true;
  } catch (e) {
    out.textContent = "JSON syntax error: " + e.message;
    out.classList.add("bad");
    editor.classList.add("invalid");
    editor.setAttribute("aria-invalid", "true");
    return false;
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
  for (const id of ["errors", "metrics", "plot", "downloads"]) $(id).hidden = true;
  $("error-list").replaceChildren();
  $("metrics-table").tBodies[0].replaceChildren();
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

function addMetricRows(body, prefix, obj) {
  for (const [k, v] of Object.entries(obj)) {
    const key = prefix ? prefix + "." + k : k;
    if (v && typeof v === "object" && !Array.isArray(v)) {
      addMetricRows(body, key, v);
      continue;
    }
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.scope = "row";
    th.textContent = key;
    const td = document.createElement("td");
    td.textContent = formatValue(v);
    if (typeof v === "number") td.classList.add("num");
    if (k === "within_limits" && typeof v === "boolean") {
      td.classList.add(v ? "ok" : "bad");
      td.textContent = v ? "yes" : "no";
    }
    tr.append(th, td);
    body.append(tr);
  }
}

function showMetrics(json) {
  const metrics = json && json.metrics;
  if (!metrics || typeof metrics !== "object") return;
  addMetricRows($("metrics-table").tBodies[0], "", metrics);
  $("metrics").hidden = false;
}

async function post(format) {
  const url = "/v1/" + $("endpoint").value + (format ? "?format=" + format : "");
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
    showMetrics(json);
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

async function download(format) {
  if (!state.last) return;
  if (format === "json") return save(state.last.json, "application/json", "json");
  if (format === "svg" && state.last.svg) return save(state.last.svg, "image/svg+xml", "svg");
  const res = await post(format);
  const text = await res.text();
  if (!res.ok) {
    setStatus("No " + format.toUpperCase() + " for this endpoint (HTTP " + res.status + ").", true);
    return;
  }
  save(text, res.headers.get("content-type") || "text/plain", format);
}

function reformat() {
  if (!checkSyntax()) return;
  $("editor").value = JSON.stringify(JSON.parse($("editor").value), null, 2);
}

async function init() {
  $("endpoint").addEventListener("change", fillExamples);
  $("example").addEventListener("change", loadExample);
  $("editor").addEventListener("input", checkSyntax);
  $("editor").addEventListener("keydown", (e) => {
    if (e.key === "Enter" && (e.ctrlKey || e.metaKey)) { e.preventDefault(); run(); }
  });
  $("run").addEventListener("click", run);
  $("format-json").addEventListener("click", reformat);
  $("dl-json").addEventListener("click", () => download("json"));
  $("dl-csv").addEventListener("click", () => download("csv"));
  $("dl-svg").addEventListener("click", () => download("svg"));
  try {
    await Promise.all([loadEndpoints(), loadExamples()]);
    fillExamples();
  } catch (e) {
    setStatus("Could not load the API description: " + e.message, true);
  }
}

document.addEventListener("DOMContentLoaded", init);

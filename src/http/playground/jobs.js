// tiptrack playground: computations run as jobs (Prefer: respond-async) with a progress bar,
// elapsed and remaining time, and a Cancel button (also Escape) that DELETEs the job.
//
// The page's script calls fetch() for its computations; this file wraps fetch for POST /v1/...
// so that each computation is posted as a job, polled, and answered as the synchronous call
// would be (same status, media type and body). A job that ends within SHOW_AFTER_MS shows no
// bar, so short computations look as before. window.tiptrackJobs.fetch is the same function
// for a script that prefers to call it explicitly.
"use strict";

(function () {
  const SHOW_AFTER_MS = 600;
  const POLL_MS = 200;
  const plainFetch = window.fetch.bind(window);
  let current = null; // { url, cancelled } of the job being watched

  function el(tag, props, children) {
    const e = document.createElement(tag);
    Object.assign(e, props || {});
    for (const c of children || []) e.append(c);
    return e;
  }

  // The progress panel, made once and placed after the status line.
  let panel = null;
  function ui() {
    if (panel) return panel;
    const bar = el("progress", { id: "job-progress", max: 1, value: 0 });
    bar.setAttribute("aria-label", "Progress of the computation");
    const label = el("span", { id: "job-label" });
    label.setAttribute("aria-live", "polite");
    const cancel = el("button", { type: "button", id: "job-cancel", textContent: "Cancel" });
    cancel.setAttribute("aria-keyshortcuts", "Escape");
    cancel.title = "Cancel the computation (Escape)";
    cancel.addEventListener("click", cancelCurrent);
    const box = el("div", { id: "job", className: "job", hidden: true }, [bar, " ", label, " ", cancel]);
    box.setAttribute("role", "group");
    box.setAttribute("aria-label", "Running job");
    const status = document.getElementById("status");
    if (status && status.parentNode) status.after(box);
    else document.body.append(box);
    panel = { box, bar, label, cancel };
    return panel;
  }

  function seconds(s) {
    if (s === null || s === undefined || !isFinite(s)) return "?";
    if (s < 60) return s.toFixed(1) + " s";
    return Math.floor(s / 60) + " min " + Math.round(s % 60) + " s";
  }

  function show(job) {
    const p = ui();
    const wasHidden = p.box.hidden;
    p.box.hidden = false;
    p.bar.value = job.progress || 0;
    const pct = Math.round((job.progress || 0) * 100);
    p.label.textContent = job.state === "queued"
      ? "Queued, waiting for a computation slot (" + seconds(job.elapsed_seconds) + ")"
      : pct + " % · " + seconds(job.elapsed_seconds) + " elapsed · " +
        (job.estimated_remaining_seconds === null ? "remaining time unknown"
          : "about " + seconds(job.estimated_remaining_seconds) + " left");
    p.cancel.disabled = false;
    if (wasHidden && document.activeElement === document.body) p.cancel.focus();
  }

  function hide() {
    if (!panel) return;
    const hadFocus = document.activeElement === panel.cancel;
    panel.box.hidden = true;
    if (hadFocus) {
      // The page re-enables its Run button once the answer is handled: focus it then.
      setTimeout(() => {
        const run = document.getElementById("run");
        if (run) run.focus();
      }, 0);
    }
  }

  async function cancelCurrent() {
    if (!current || current.cancelled) return;
    current.cancelled = true;
    if (panel) {
      panel.cancel.disabled = true;
      panel.label.textContent = "Cancelling…";
    }
    try {
      await plainFetch(current.url, { method: "DELETE" });
    } catch (_) { /* the poll reports what happened */ }
  }

  document.addEventListener("keydown", (e) => {
    if (e.key === "Escape" && current && !current.cancelled) {
      e.preventDefault();
      cancelCurrent();
    }
  });

  const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

  // The answer the synchronous call would have given, from an ended job.
  function answer(job) {
    if (job.state === "succeeded") {
      const type = job.media_type || "application/json";
      const body = typeof job.result === "string" && !type.startsWith("application/json")
        ? job.result
        : JSON.stringify(job.result);
      const headers = { "content-type": type };
      if (job.within_limits !== null && job.within_limits !== undefined) {
        headers["tiptrack-within-limits"] = String(job.within_limits);
      }
      return new Response(body, { status: 200, headers });
    }
    if (job.state === "cancelled") {
      const err = new Error("cancelled");
      err.name = "AbortError";
      throw err;
    }
    const problem = job.problem || { title: "Job " + job.state, status: 500, errors: [] };
    return new Response(JSON.stringify(problem), {
      status: problem.status || 500,
      headers: { "content-type": "application/problem+json" },
    });
  }

  async function jobFetch(url, init) {
    const headers = new Headers((init && init.headers) || {});
    headers.set("prefer", "respond-async");
    const res = await plainFetch(url, Object.assign({}, init, { headers }));
    if (res.status !== 202) return res; // 4xx/5xx before the job, or a server without jobs
    const location = res.headers.get("location");
    let job = await res.json();
    const watch = { url: location, cancelled: false };
    current = watch;
    const started = performance.now();
    try {
      while (job.state === "queued" || job.state === "running") {
        await sleep(POLL_MS);
        const r = await plainFetch(location);
        if (!r.ok) {
          return r; // 404 after expiry, ...
        }
        job = await r.json();
        if (performance.now() - started > SHOW_AFTER_MS && (job.state === "queued" || job.state === "running")) {
          show(job);
        }
      }
      return answer(job);
    } finally {
      if (current === watch) current = null;
      hide();
    }
  }

  function isComputation(url, init) {
    const method = ((init && init.method) || "GET").toUpperCase();
    if (method !== "POST" || typeof url !== "string") return false;
    const path = url.split("?")[0];
    return path.startsWith("/v1/") && !path.startsWith("/v1/jobs");
  }

  window.fetch = function (url, init) {
    return isComputation(url, init) ? jobFetch(url, init) : plainFetch(url, init);
  };
  window.tiptrackJobs = { fetch: jobFetch, cancel: cancelCurrent };
})();

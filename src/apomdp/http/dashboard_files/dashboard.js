/* apomdp live dashboard and operator console: vanilla JavaScript, no dependencies, no build.
 *
 * Every page is a static shell; everything shown comes from the API, fetched with the
 * server's token (asked once, kept in this tab's sessionStorage, sent as a bearer token).
 *   /ui                 polls GET /v1/sessions every second;
 *   /ui/sessions/{id}   polls GET /v1/sessions/{id}/history?since=K every second (only the
 *                       steps it does not have yet, plus the last one it has, to notice an
 *                       undo), GET /v1/sessions/{id}/events at most every 2 s (and right
 *                       after an operator action), GET /v1/sessions/{id}/model at most every
 *                       2 s while steps come in; its operator panel POSTs the actions;
 *   /ui/studies         polls GET /v1/studies every second;
 *   /ui/studies/{name}  polls GET /v1/studies/{name} every second; enrols and closes.
 * Charts are drawn here: inline SVG for the time series, a canvas for the model's heatmap.
 * Text from the server is only ever set as text (textContent), never parsed as HTML.
 * A button stays disabled while its request runs, so a double click sends it once.
 */
(function () {
  "use strict";

  const ROOT = document.body.getAttribute("data-root") || "";
  const PAGE = document.body.getAttribute("data-page");
  const TOKEN_KEY = "apomdp.token";
  const POLL_MS = 1000;
  const MODEL_MS = 2000;
  const EVENTS_MS = 2000;
  const SVG_NS = "http://www.w3.org/2000/svg";
  const RAMP = ["#f7fbff", "#c6dbef", "#6baed6", "#2171b5", "#08306b"]; // as in the CSS legend
  const UNSEEN = "#eceff3";

  // ------------------------------------------------------------------ requests
  class AuthNeeded extends Error {}
  class ApiError extends Error {
    constructor(status, detail) {
      super(detail);
      this.status = status;
    }
  }

  function storedToken() {
    try {
      return window.sessionStorage.getItem(TOKEN_KEY);
    } catch (e) {
      return null;
    }
  }

  /** The error text of a reply body: its `detail` ("field: message"), whatever its shape. */
  function detailOf(body, status) {
    const d = body && body.detail;
    if (typeof d === "string") return d;
    if (d !== undefined && d !== null) return JSON.stringify(d);
    return "HTTP " + status;
  }

  /** A JSON request to the API (GET, or POST of `body` as JSON), with the stored token. */
  async function api(path, method, body) {
    const headers = { Accept: "application/json" };
    const token = storedToken();
    if (token) headers.Authorization = "Bearer " + token;
    const init = { method: method || "GET", headers: headers, cache: "no-store", credentials: "omit" };
    if (init.method !== "GET") {
      headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body === undefined ? {} : body);
    }
    let r;
    try {
      r = await fetch(ROOT + path, init);
    } catch (e) {
      throw new ApiError(0, "server unreachable; retrying");
    }
    let reply = null;
    try {
      reply = await r.json();
    } catch (e) {
      reply = null;
    }
    if (r.status === 401) throw new AuthNeeded(token ? "refused" : "needed");
    if (!r.ok) throw new ApiError(r.status, detailOf(reply, r.status));
    return reply;
  }

  function post(path, body) {
    return api(path, "POST", body);
  }

  // --------------------------------------------------------------- small DOM
  const $ = (id) => document.getElementById(id);

  function el(tag, attrs, text) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }

  function svg(tag, attrs, text) {
    const e = document.createElementNS(SVG_NS, tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }

  function clear(node) {
    while (node.firstChild) node.removeChild(node.firstChild);
  }

  function fmt(v, digits) {
    if (v === null || v === undefined || Number.isNaN(v)) return "—";
    if (Number.isInteger(v)) return Math.abs(v) >= 1e6 ? v.toExponential(2) : String(v);
    const a = Math.abs(v);
    if (a >= 1e6 || (a > 0 && a < 1e-3)) return v.toExponential(2);
    return v.toFixed(digits === undefined ? (a >= 100 ? 1 : 3) : digits);
  }

  function pct(v) {
    return v === null || v === undefined ? "—" : (100 * v).toFixed(1) + " %";
  }

  function clock(at) {
    return new Date(at * 1000).toLocaleTimeString();
  }

  function setStatus(text, bad) {
    const s = $("status");
    s.textContent = text;
    s.classList.toggle("error", !!bad);
  }

  /** A message next to a control: the outcome of an action, or its error (in red). */
  function say(node, text, bad) {
    node.textContent = text || "";
    node.classList.toggle("error", !!bad);
    node.classList.toggle("ok", !bad && !!text);
  }

  /** A small coloured label: `kind` picks its colour (a state name: running, paused, ...). */
  function pill(text, kind) {
    return el("span", { class: "pill " + (kind || text) }, text);
  }

  /** Seconds as m:ss (h:mm:ss from an hour on). */
  function duration(seconds) {
    const t = Math.max(0, Math.floor(seconds || 0));
    const h = Math.floor(t / 3600);
    const m = Math.floor((t % 3600) / 60);
    const ss = String(t % 60).padStart(2, "0");
    return h ? h + ":" + String(m).padStart(2, "0") + ":" + ss : m + ":" + ss;
  }

  function date(at) {
    return new Date(at * 1000).toLocaleString();
  }

  /** A session's state as the study page names it: pending, running, paused or complete. */
  function sessionState(op, steps) {
    if (op && op.complete) return "complete";
    if (op && op.paused) return "paused";
    return steps ? "running" : "pending";
  }

  /** The last path segment of this page's address (a session id, a study name). */
  function lastSegment() {
    const parts = window.location.pathname.split("/");
    return decodeURIComponent(parts[parts.length - 1] || "");
  }

  function link(href, text) {
    return el("a", { href: ROOT + href }, text);
  }

  const sessionHref = (id) => "/ui/sessions/" + encodeURIComponent(id);
  const studyHref = (name) => "/ui/studies/" + encodeURIComponent(name);

  /** The header's links between the pages (the current one marked). */
  function fillNav() {
    const nav = $("nav");
    if (!nav) return;
    const here = { sessions: "/ui", session: "/ui", studies: "/ui/studies", study: "/ui/studies" }[PAGE];
    for (const [href, text] of [["/ui", "sessions"], ["/ui/studies", "studies"]]) {
      const a = link(href, text);
      if (href === here) a.setAttribute("aria-current", "page");
      nav.appendChild(a);
    }
  }

  // ------------------------------------------------------------- token & loop
  /** The running page's loop: refresh() polls now; authFailed(e) handles an action's 401. */
  let app = { refresh: () => {}, authFailed: () => {} };

  /**
   * Runs fn() (one request) with setBusy(true) meanwhile, so its buttons stay disabled and a
   * double click sends it once. Its error's detail is shown in `msg`; a 401 asks for the
   * token. Returns fn's result, or null when it failed.
   */
  async function act(setBusy, msg, fn) {
    setBusy(true);
    try {
      const out = await fn();
      if (msg) say(msg, "", false);
      return out;
    } catch (e) {
      if (e instanceof AuthNeeded) {
        app.authFailed(e);
        return null;
      }
      if (!(e instanceof ApiError)) throw e;
      if (msg) say(msg, e.message, true);
      return null;
    } finally {
      setBusy(false);
    }
  }

  /** Runs page.tick() every POLL_MS; on a 401 wipes the page's data and asks for the token. */
  function startPage(page) {
    let timer = null;
    let running = false;
    let ticking = false;
    let again = false;
    const form = $("auth-form");
    const forget = $("forget");

    async function loop() {
      timer = null;
      if (!running) return;
      ticking = true;
      try {
        await page.tick();
        setStatus("live · " + new Date().toLocaleTimeString());
      } catch (e) {
        if (e instanceof AuthNeeded) {
          askToken(e.message === "refused");
          return;
        }
        if (!(e instanceof ApiError)) throw e;
        setStatus(e.message, true);
      } finally {
        ticking = false;
      }
      if (!running) return;
      if (again) {
        again = false;
        timer = window.setTimeout(loop, 0);
      } else {
        timer = window.setTimeout(loop, POLL_MS);
      }
    }

    /** Poll now (after an action), or right after the poll under way. */
    function refresh() {
      if (!running) return;
      if (ticking) {
        again = true;
        return;
      }
      if (timer !== null) window.clearTimeout(timer);
      loop();
    }

    function start() {
      running = true;
      $("auth").hidden = true;
      forget.hidden = !storedToken();
      loop();
    }

    function stop() {
      running = false;
      again = false;
      if (timer !== null) window.clearTimeout(timer);
      timer = null;
    }

    function askToken(refused) {
      stop();
      page.wipe();
      if (refused) window.sessionStorage.removeItem(TOKEN_KEY);
      const msg = $("auth-message");
      msg.textContent = refused
        ? "The server refused that token; enter the server's token."
        : "This server needs its token to show session data.";
      msg.classList.toggle("error", refused);
      forget.hidden = true;
      $("auth").hidden = false;
      setStatus("token needed", true);
      $("token").focus();
    }

    form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      const value = $("token").value.trim();
      if (!value) return;
      window.sessionStorage.setItem(TOKEN_KEY, value);
      $("token").value = "";
      start();
    });
    forget.addEventListener("click", () => {
      window.sessionStorage.removeItem(TOKEN_KEY);
      askToken(false);
    });
    app = { refresh: refresh, authFailed: (e) => askToken(e.message === "refused") };
    start();
  }

  // ============================================================ sessions page
  function sessionsPage() {
    const body = document.querySelector("#sessions tbody");
    let shown = null; // the JSON of the rows drawn (redrawn only when it changes)

    function wipe() {
      shown = null;
      clear(body);
      $("count").textContent = "";
      $("content").hidden = true;
    }

    /** The study cells of a session: study (a link), participant, condition (order). */
    function studyCells(tr, op) {
      const st = op && op.study;
      const cell = el("td", { class: "study" }, st ? null : "—");
      if (st) cell.appendChild(link(studyHref(st.study), st.study));
      tr.appendChild(cell);
      tr.appendChild(el("td", { class: "participant" }, st ? st.participant : "—"));
      tr.appendChild(el("td", { class: "condition" }, st ? st.condition + " (" + st.position + ")" : "—"));
    }

    function stateCell(s) {
      const state = sessionState(s.operator, s.steps);
      const cell = el("td", { class: "state-cell", "data-state": state });
      cell.appendChild(pill(state));
      if (s.operator && s.operator.excluded !== null) {
        const x = pill("excluded");
        x.setAttribute("title", s.operator.excluded);
        cell.appendChild(document.createTextNode(" "));
        cell.appendChild(x);
      }
      return cell;
    }

    function row(s) {
      const tr = el("tr", { "data-session": s.id });
      const idCell = el("td", { class: "id" });
      idCell.appendChild(link(sessionHref(s.id), s.id));
      tr.appendChild(idCell);
      studyCells(tr, s.operator);
      tr.appendChild(stateCell(s));
      tr.appendChild(el("td", { class: "scenario" }, s.scenario));
      tr.appendChild(el("td", { class: "reward" }, s.reward));
      tr.appendChild(el("td", { class: "num steps" }, s.steps));
      tr.appendChild(el("td", { class: "num policy" }, s.policy_version));
      const last = s.last_action_name === null ? "—" : s.last_action_name;
      tr.appendChild(el("td", { class: "action" }, last));
      tr.appendChild(el("td", { class: "num entropy" }, fmt(s.mean_entropy, 3)));
      tr.appendChild(el("td", { class: "num top3" }, pct(s.top_value_share)));
      return tr;
    }

    async function tick() {
      const rows = (await api("/v1/sessions")).sessions; // one request: the list has it all
      const json = JSON.stringify(rows);
      if (json !== shown) {
        shown = json;
        clear(body);
        for (const s of rows) body.appendChild(row(s));
      }
      $("count").textContent = "(" + rows.length + ")";
      $("empty").hidden = rows.length > 0;
      $("content").hidden = false;
    }

    return { tick: tick, wipe: wipe };
  }

  // ============================================================= studies pages
  function studiesPage() {
    const body = document.querySelector("#studies tbody");
    let shown = null;

    function wipe() {
      shown = null;
      clear(body);
      $("count").textContent = "";
      $("content").hidden = true;
    }

    function row(st) {
      const tr = el("tr", { "data-study": st.name });
      const name = el("td", { class: "id" });
      name.appendChild(link(studyHref(st.name), st.name));
      tr.appendChild(name);
      tr.appendChild(el("td", { class: "design" }, st.design));
      tr.appendChild(el("td", { class: "conditions" }, st.conditions.join(", ")));
      tr.appendChild(el("td", { class: "num enrolled" }, st.enrolled + " / " + st.planned));
      tr.appendChild(el("td", { class: "num waiting" }, st.waiting));
      tr.appendChild(el("td", { class: "num running" }, st.running));
      tr.appendChild(el("td", { class: "num done" }, st.done));
      const state = el("td", { class: "open-state" });
      const closed = st.closed !== null;
      state.appendChild(pill(closed ? "closed" : "open"));
      if (closed) state.setAttribute("title", "closed " + date(st.closed));
      tr.appendChild(state);
      return tr;
    }

    async function tick() {
      const rows = (await api("/v1/studies")).studies;
      const json = JSON.stringify(rows);
      if (json !== shown) {
        shown = json;
        clear(body);
        for (const st of rows) body.appendChild(row(st));
      }
      $("count").textContent = "(" + rows.length + ")";
      $("empty").hidden = rows.length > 0;
      $("content").hidden = false;
    }

    return { tick: tick, wipe: wipe };
  }

  function studyPage() {
    const name = lastSegment();
    $("study-name").textContent = name;
    document.title = "apomdp · study " + name;
    const base = "/v1/studies/" + encodeURIComponent(name);
    const body = document.querySelector("#participants tbody");
    let study = null;
    let shown = null;
    let busy = false;

    function wipe() {
      study = null;
      shown = null;
      clear(body);
      clear($("study-facts"));
      clear($("enrol-replaces"));
      for (const id of ["study-description", "study-next", "study-assignment", "count", "study-state"]) {
        $(id).textContent = "";
      }
      for (const id of ["enrol-message", "close-message"]) say($(id), "", false);
      $("close-confirm").hidden = true;
      $("content").hidden = true;
      $("missing").hidden = true;
    }

    function fact(dl, term, value) {
      dl.appendChild(el("dt", {}, term));
      dl.appendChild(el("dd", {}, value));
    }

    function drawAbout(s) {
      $("study-description").textContent = s.description || "No description.";
      $("study-description").classList.toggle("muted", !s.description);
      const st = $("study-state");
      st.className = "pill " + (s.closed === null ? "open" : "closed");
      st.textContent = s.closed === null ? "open" : "closed " + date(s.closed);
      const dl = $("study-facts");
      clear(dl);
      fact(dl, "Design", s.design === "within" ? "within subjects" : "between subjects");
      fact(dl, "Conditions", s.conditions.join(", "));
      fact(dl, "Sessions per participant", String(s.sessions_per_participant));
      fact(dl, "Session length", s.length);
      fact(dl, "Scenario", s.scenario);
      fact(dl, "Seed", String(s.seed));
      fact(dl, "Questionnaires", s.questionnaires.length ? s.questionnaires.join(", ") : "none");
      fact(dl, "Participants", s.enrolled + " of " + s.planned + " planned enrolled · " +
        s.waiting + " waiting · " + s.running + " running · " + s.done + " done");
      fact(dl, "Created", date(s.created));
    }

    function drawNext(s) {
      const next = $("study-next");
      clear(next);
      if (s.next_participant === null) {
        next.textContent = "Nobody enrolled is waiting.";
      } else {
        const p = s.participants.find((q) => q.participant === s.next_participant);
        next.appendChild(document.createTextNode("Next to run: "));
        next.appendChild(el("strong", { id: "next-participant" }, s.next_participant));
        if (p && p.next_session) {
          next.appendChild(document.createTextNode(" · session "));
          next.appendChild(link(sessionHref(p.next_session), p.next_session));
        }
      }
      $("study-assignment").textContent =
        s.closed !== null || !s.next_assignment.length
          ? "Closed: no more enrolments."
          : "The next participant enrolled gets: " + s.next_assignment.join(" → ");
    }

    /** One row per session; the participant's cells span its sessions' rows. */
    function participantRows(p) {
      const out = [];
      const span = String(Math.max(1, p.sessions.length));
      p.sessions.forEach((ss, k) => {
        const tr = el("tr", { "data-participant": p.participant, "data-session": ss.id });
        if (study.next_participant === p.participant) tr.classList.add("next");
        if (k === 0) {
          const who = el("td", { class: "participant", rowspan: span }, p.participant);
          if (p.replaces !== null) who.appendChild(el("span", { class: "replaces" }, "replaces " + p.replaces));
          tr.appendChild(who);
          const state = el("td", { class: "pstate", rowspan: span, "data-state": p.state });
          state.appendChild(pill(p.state));
          tr.appendChild(state);
        }
        tr.appendChild(el("td", { class: "num order" }, ss.position));
        const sc = el("td", { class: "id session" });
        sc.appendChild(link(sessionHref(ss.id), ss.id));
        tr.appendChild(sc);
        tr.appendChild(el("td", { class: "condition" }, ss.condition));
        const of = study.max_steps === null ? "" : " / " + study.max_steps;
        tr.appendChild(el("td", { class: "num steps" }, ss.steps + of));
        const state = el("td", { class: "sstate", "data-state": ss.state });
        state.appendChild(pill(ss.state));
        if (ss.finished !== null) state.appendChild(el("span", { class: "why-note" }, " finished: " + ss.finished));
        tr.appendChild(state);
        const ex = el("td", { class: "excluded" + (ss.excluded === null ? " muted" : "") }, ss.excluded === null ? "—" : ss.excluded);
        tr.appendChild(ex);
        out.push(tr);
      });
      return out;
    }

    /** The enrolled participants a new one may replace (keeping the choice made). */
    function fillReplaces(s) {
      const sel = $("enrol-replaces");
      const keep = sel.value;
      clear(sel);
      sel.appendChild(el("option", { value: "" }, "nobody (a new slot)"));
      for (const p of s.participants) sel.appendChild(el("option", { value: p.participant }, p.participant));
      sel.value = s.participants.some((p) => p.participant === keep) ? keep : "";
    }

    function render() {
      const closed = !study || study.closed !== null;
      $("enrol-add").disabled = busy || closed;
      $("enrol-id").disabled = closed;
      $("enrol-replaces").disabled = closed;
      $("close-study").disabled = busy || closed;
      $("close-study").textContent = study && study.closed !== null ? "Closed" : "Close study…";
      $("close-yes").disabled = busy;
      if (closed) $("close-confirm").hidden = true;
    }

    function setBusy(b) {
      busy = b;
      render();
    }

    function draw(s) {
      study = s;
      const json = JSON.stringify(s);
      if (json === shown) return;
      shown = json;
      drawAbout(s);
      drawNext(s);
      fillReplaces(s);
      clear(body);
      for (const p of s.participants) for (const tr of participantRows(p)) body.appendChild(tr);
      $("count").textContent = "(" + s.participants.length + ")";
      $("empty").hidden = s.participants.length > 0;
      render();
    }

    async function tick() {
      let s;
      try {
        s = await api(base);
      } catch (e) {
        if (e instanceof ApiError && e.status === 404) {
          wipe();
          $("missing-message").textContent = e.message;
          $("missing").hidden = false;
          return;
        }
        throw e;
      }
      $("missing").hidden = true;
      $("content").hidden = false;
      draw(s);
    }

    $("enrol-form").addEventListener("submit", async (ev) => {
      ev.preventDefault();
      if (busy) return;
      const input = $("enrol-id");
      const id = input.value.trim();
      const msg = $("enrol-message");
      if (!id) {
        say(msg, "participant: enter an id", true);
        return;
      }
      const replaces = $("enrol-replaces").value;
      const request = replaces ? { participant: id, replaces: replaces } : { participant: id };
      const p = await act(setBusy, msg, () => post(base + "/participants", request));
      if (p === null) return;
      input.value = "";
      $("enrol-replaces").value = "";
      const sessions = p.sessions.map((x) => x.id).join(", ");
      const who = p.participant + (p.replaces ? " (replacing " + p.replaces + ")" : "");
      say(msg, "Enrolled " + who + ": " + p.conditions.join(" → ") + " (" + sessions + ")", false);
      app.refresh();
    });
    $("close-study").addEventListener("click", () => {
      $("close-text").textContent =
        "Close " + name + "? No more participants can enrol, and its sessions take no more steps.";
      $("close-confirm").hidden = false;
    });
    $("close-no").addEventListener("click", () => {
      $("close-confirm").hidden = true;
    });
    $("close-yes").addEventListener("click", async () => {
      if (busy) return;
      const s = await act(setBusy, $("close-message"), () => post(base + "/close"));
      $("close-confirm").hidden = true;
      if (s === null) return;
      say($("close-message"), "Closed " + s.name + ".", false);
      draw(s);
    });

    return { tick: tick, wipe: wipe };
  }

  // ============================================================== charts (SVG)
  function niceTicks(lo, hi, count, integer) {
    if (!(hi > lo)) hi = lo + 1;
    const raw = (hi - lo) / Math.max(1, count);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const r = raw / mag;
    let step = mag * (r >= 7.5 ? 10 : r >= 3.5 ? 5 : r >= 1.5 ? 2 : 1);
    if (integer) step = Math.max(1, Math.round(step));
    const out = [];
    for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) {
      out.push(Number(v.toPrecision(12)));
    }
    return out;
  }

  /** Tick texts with as many decimals as the tick spacing needs (4.5, not 4.500). */
  function tickLabels(ticks) {
    const step = ticks.length > 1 ? Math.abs(ticks[1] - ticks[0]) : 1;
    const big = ticks.some((t) => Math.abs(t) >= 1e6);
    const decimals = Math.max(0, Math.min(6, -Math.floor(Math.log10(step) + 1e-9)));
    return ticks.map((t) => (big ? t.toExponential(1) : t.toFixed(decimals)));
  }

  const PAD = 6; // the data's inset from the axes, in pixels

  function scale(d0, d1, r0, r1) {
    const k = d1 === d0 ? 0 : (r1 - r0) / (d1 - d0);
    return (v) => r0 + (v - d0) * k;
  }

  function truncate(text, n) {
    return text.length > n ? text.slice(0, n - 1) + "…" : text;
  }

  /** Left margin wide enough for labels of up to `chars` characters (11 px font). */
  function marginFor(labels) {
    const longest = labels.reduce((m, s) => Math.max(m, truncate(s, 22).length), 0);
    return Math.min(170, Math.max(56, Math.round(longest * 6.4) + 18));
  }

  /** Indices to draw out of n points at `px` pixels: all, or per bucket its min and max. */
  function decimate(ys, px) {
    const n = ys.length;
    if (n <= 2 * px) return ys.map((_, i) => i);
    const per = n / px;
    const out = [];
    for (let b = 0; b < px; b++) {
      const lo = Math.floor(b * per);
      const hi = Math.min(n, Math.floor((b + 1) * per));
      let imin = lo;
      let imax = lo;
      for (let i = lo; i < hi; i++) {
        if (ys[i] < ys[imin]) imin = i;
        if (ys[i] > ys[imax]) imax = i;
      }
      if (imin < imax) out.push(imin, imax);
      else if (imax < imin) out.push(imax, imin);
      else out.push(imin);
    }
    return out;
  }

  /** The step axis at height y0, from pixel x0 to x1 (the data inset by PAD within), with its
   * title centred below the tick labels (30 px below y0). */
  const BUCKET = 3; // pixels per column of a density strip

  /**
   * Per column of BUCKET pixels, how many steps fall in it and how many of them have each
   * category (cat(i) in 0..n-1): [{x, total, counts}], for charts with more steps than pixels.
   */
  function buckets(xs, x, x0, width, n, cat) {
    const cols = Math.max(1, Math.floor(width / BUCKET));
    const out = [];
    for (let b = 0; b < cols; b++) out.push({ x: x0 + b * BUCKET, total: 0, counts: new Array(n).fill(0) });
    for (let i = 0; i < xs.length; i++) {
      const b = Math.min(cols - 1, Math.max(0, Math.floor((x(xs[i]) - x0) / BUCKET)));
      out[b].total += 1;
      out[b].counts[cat(i)] += 1;
    }
    return out.filter((b) => b.total > 0);
  }

  /** Whether a chart of n steps over `width` pixels is drawn as a density strip. */
  function dense(n, width) {
    return n > width / BUCKET;
  }

  function xAxis(g, x, domain, y0, x0, x1) {
    const ticks = niceTicks(domain[0], domain[1], Math.max(2, Math.floor((x1 - x0) / 90)), true);
    const axis = svg("g", { class: "axis" });
    axis.appendChild(svg("line", { x1: x0, x2: x1, y1: y0, y2: y0 }));
    for (const t of ticks) {
      if (t < domain[0] || t > domain[1]) continue;
      axis.appendChild(svg("line", { x1: x(t), x2: x(t), y1: y0, y2: y0 + 4 }));
      axis.appendChild(svg("text", { x: x(t), y: y0 + 15, "text-anchor": "middle" }, t));
    }
    axis.appendChild(svg("text", { class: "axis-title", x: (x0 + x1) / 2, y: y0 + 29, "text-anchor": "middle" }, "step"));
    g.appendChild(axis);
  }

  function frame(container, height) {
    clear(container);
    const width = Math.max(320, container.clientWidth || 600);
    const root = svg("svg", { width: width, height: height, viewBox: "0 0 " + width + " " + height });
    container.appendChild(root);
    return { root: root, width: width, height: height };
  }

  function emptyChart(container, text) {
    clear(container);
    container.appendChild(el("div", { class: "empty" }, text));
  }

  /** A line chart of ys over steps xs, with a y axis of nice ticks. */
  function lineChart(container, xs, ys, domain, cls, yTitle) {
    const pts = [];
    for (let i = 0; i < xs.length; i++) if (ys[i] !== null) pts.push(i);
    if (!pts.length) return emptyChart(container, "No steps yet.");
    let lo = Infinity;
    let hi = -Infinity;
    for (const i of pts) {
      lo = Math.min(lo, ys[i]);
      hi = Math.max(hi, ys[i]);
    }
    if (hi - lo < 1e-12) {
      const pad = Math.abs(hi) > 0 ? Math.abs(hi) * 0.05 : 1;
      lo -= pad;
      hi += pad;
    }
    const yt = niceTicks(lo, hi, 4, false);
    lo = Math.min(lo, yt[0]);
    hi = Math.max(hi, yt[yt.length - 1]);
    const labels = tickLabels(yt);
    const f = frame(container, 226);
    const left = marginFor(labels);
    const m = { l: left, r: 16, t: 22, b: 40 };
    const x = scale(domain[0], domain[1], m.l + PAD, f.width - m.r - PAD);
    const y = scale(lo, hi, f.height - m.b, m.t);
    const g = f.root;
    const axis = svg("g", { class: "axis" });
    yt.forEach((t, k) => {
      g.appendChild(svg("line", { class: "gridline", x1: m.l, x2: f.width - m.r, y1: y(t), y2: y(t) }));
      axis.appendChild(svg("text", { x: m.l - 6, y: y(t) + 4, "text-anchor": "end" }, labels[k]));
    });
    axis.appendChild(svg("line", { x1: m.l, x2: m.l, y1: m.t, y2: f.height - m.b }));
    g.appendChild(axis);
    xAxis(g, x, domain, f.height - m.b, m.l, f.width - m.r);
    if (yTitle) {
      g.appendChild(svg("text", { class: "axis-title", x: m.l, y: 11, "text-anchor": "middle" }, yTitle));
    }
    const vals = pts.map((i) => ys[i]);
    const keep = decimate(vals, f.width - m.l - m.r - 2 * PAD);
    let d = "";
    keep.forEach((k, j) => {
      const i = pts[k];
      d += (j ? "L" : "M") + x(xs[i]).toFixed(1) + " " + y(ys[i]).toFixed(1);
    });
    g.appendChild(svg("path", { class: "series " + cls, d: d }));
    if (pts.length <= 60) {
      for (const i of pts) {
        const c = svg("circle", { class: "mark", cx: x(xs[i]), cy: y(ys[i]), r: 2.2 });
        c.appendChild(svg("title", {}, "step " + xs[i] + ": " + fmt(ys[i])));
        g.appendChild(c);
      }
    }
  }

  // ========================================================= operator console
  const EVENT_NAMES = {
    annotation: "note",
    pause: "pause",
    resume: "resume",
    override: "override",
    cancel_override: "override cancelled",
    undo: "undo",
    exclude: "exclude",
    include: "include",
    finish: "finish",
  };

  /**
   * The session page's operator panel, annotations and events. `view` gives the page's
   * state: meta() (the latest history reply), last() (the last step's record) and
   * labelled(obs) (a state by its labels).
   */
  function operatorConsole(base, view) {
    let operator = null; // the latest operator state, from a poll or an action's reply
    let events = [];
    let eventsAt = 0; // when the events were last fetched (0: fetch at the next poll)
    let epoch = 0; // bumped by every action: a poll started before it is not applied
    let busy = false;
    let noting = false;
    let undoFor = null; // the step the open undo confirmation removes

    function wipe() {
      operator = null;
      events = [];
      eventsAt = 0;
      undoFor = null;
      clear(document.querySelector("#events tbody"));
      clear($("op-action"));
      for (const id of ["op-state", "op-pending-name", "op-excluded-reason", "events-count"]) {
        $(id).textContent = "";
      }
      for (const id of ["op-message", "note-message"]) say($(id), "", false);
      $("undo-confirm").hidden = true;
      $("finish-confirm").hidden = true;
    }

    /** Once the actions are known: the override's choices. */
    function setup(actions) {
      const sel = $("op-action");
      clear(sel);
      actions.forEach((name) => sel.appendChild(el("option", { value: name }, name)));
    }

    function steps() {
      const m = view.meta();
      return m ? m.steps : 0;
    }

    /** Every control's label and whether it applies now (nothing runs twice while busy). */
    function render() {
      const op = operator;
      if (!op) return;
      const n = steps();
      const state = sessionState(op, n);
      const done = op.complete;
      const st = $("op-state");
      st.className = "pill " + state;
      st.textContent = state;
      $("op-excluded-pill").hidden = op.excluded === null;
      const pause = $("op-pause");
      pause.textContent = op.paused ? "Resume" : "Pause";
      pause.classList.toggle("resume", op.paused);
      pause.disabled = busy || done;
      $("op-pause-note").textContent = done
        ? "The session is complete: it takes no more steps."
        : op.paused
          ? "Paused: the robot's steps are refused (409) until you resume."
          : "While paused the robot's steps are refused (409).";
      $("op-action").disabled = busy || done;
      $("op-override").disabled = busy || done;
      const pending = op.pending_override !== null;
      $("op-pending").hidden = !pending;
      $("op-pending-name").textContent = pending ? op.pending_override_name : "";
      $("op-cancel").disabled = busy || done;
      $("op-undo").disabled = busy || done || n === 0;
      // the confirmation names the step it removes: a new step (or another undo) voids it
      if (undoFor !== null && (undoFor !== n || done)) closeUndo("The steps changed meanwhile: undo again if needed.");
      $("undo-yes").disabled = busy;
      const excluded = op.excluded !== null;
      $("op-excluded").hidden = !excluded;
      $("op-excluded-reason").textContent = excluded ? op.excluded : "";
      $("op-reason").hidden = excluded;
      $("op-exclude").hidden = excluded;
      $("op-exclude").disabled = busy;
      $("op-include").disabled = busy;
      $("op-finish").disabled = busy || done;
      $("op-finish-reason").disabled = done;
      $("finish-yes").disabled = busy;
      if (done) $("finish-confirm").hidden = true;
      $("note-add").disabled = noting;
    }

    /** An operator state from a poll started at `at` (an epoch): dropped if an action came since. */
    function polled(op, at) {
      if (at !== epoch || busy) return;
      operator = op;
      render();
    }

    function setBusy(b) {
      busy = b;
      render();
    }

    /** POST an operator action; its reply's state is shown at once, then the page polls. */
    async function run(path, body) {
      const reply = await act(setBusy, $("op-message"), () => post(base + path, body));
      epoch += 1;
      if (reply === null) return null;
      operator = reply.operator;
      events.push(reply.event);
      eventsAt = 0;
      drawEvents();
      render();
      app.refresh();
      return reply;
    }

    /** An action's outcome, next to the controls. */
    function tell(text) {
      say($("op-message"), text, false);
    }

    // --------------------------------------------------------------- events
    function detailText(e) {
      const d = e.detail || {};
      switch (e.kind) {
        case "annotation":
          return d.text;
        case "pause":
          return "steps refused until resumed";
        case "resume":
          return "steps accepted again";
        case "override":
          return "the next step answers " + d.action_name;
        case "cancel_override":
          return "the next step answers the policy's action";
        case "undo":
          return "removed step " + d.step + ": " + view.labelled(d.observation) + " → " + d.action_name;
        case "exclude":
          return d.reason;
        case "include":
          return "back in the analysis";
        case "finish":
          return d.reason;
        default:
          return JSON.stringify(d);
      }
    }

    function drawEvents() {
      const body = document.querySelector("#events tbody");
      clear(body);
      for (const e of events.slice().reverse()) {
        const tr = el("tr", { "data-seq": String(e.seq), "data-kind": e.kind });
        tr.appendChild(el("td", { class: "time" }, clock(e.at)));
        tr.appendChild(el("td", { class: "num step" }, e.step));
        const kind = el("td", { class: "kind" });
        kind.appendChild(pill(EVENT_NAMES[e.kind] || e.kind, "ev-" + e.kind));
        tr.appendChild(kind);
        tr.appendChild(el("td", { class: "detail" }, detailText(e)));
        body.appendChild(tr);
      }
      if (!events.length) {
        const tr = el("tr");
        tr.appendChild(el("td", { colspan: "4", class: "muted" }, "No notes or operator actions yet."));
        body.appendChild(tr);
      }
      $("events-count").textContent = "(" + events.length + ")";
    }

    /**
     * At a poll started at `at` (mark()'s epoch then): the operator state of the history
     * reply, and the events every EVENTS_MS (or at once after an action).
     */
    async function tick(op, at) {
      polled(op, at);
      const now = Date.now();
      if (now - eventsAt < EVENTS_MS) return;
      eventsAt = now;
      const reply = await api(base + "/events");
      if (at !== epoch) return; // an action's own reply is newer
      const changed = JSON.stringify(reply.events) !== JSON.stringify(events);
      events = reply.events;
      if (changed || !document.querySelector("#events tbody").firstChild) drawEvents();
      polled(reply.operator, at);
    }

    // ------------------------------------------------------------- controls
    function closeUndo(text) {
      undoFor = null;
      $("undo-confirm").hidden = true;
      if (text) say($("op-message"), text, false);
    }

    $("op-pause").addEventListener("click", async () => {
      if (busy || !operator) return;
      const resume = operator.paused;
      const r = await run(resume ? "/resume" : "/pause");
      if (r) tell(resume ? "Resumed: steps are accepted again." : "Paused: the robot's steps are refused.");
    });
    $("op-override").addEventListener("click", async () => {
      if (busy) return;
      const name = $("op-action").value;
      const r = await run("/override", { action: name });
      if (r) tell("The next step answers " + r.operator.pending_override_name + ".");
    });
    $("op-cancel").addEventListener("click", async () => {
      if (busy) return;
      if (await run("/override/cancel")) tell("Override cancelled: the policy chooses again.");
    });
    $("op-undo").addEventListener("click", () => {
      const last = view.last();
      if (!last) return;
      undoFor = steps();
      $("undo-text").textContent =
        "Remove step " + last.step + " (" + view.labelled(last.observation) + " → " + last.action_name +
        ")? The model goes back to before it; the robot reports that state again.";
      $("undo-confirm").hidden = false;
    });
    $("undo-no").addEventListener("click", () => closeUndo(""));
    $("undo-yes").addEventListener("click", async () => {
      if (busy || undoFor === null) return;
      const r = await run("/undo");
      closeUndo("");
      if (r) tell("Removed step " + r.event.detail.step + ".");
    });
    $("op-exclude").addEventListener("click", async () => {
      if (busy) return;
      const r = await run("/exclude", { reason: $("op-reason").value.trim() });
      if (r) {
        $("op-reason").value = "";
        tell("Excluded from the analysis.");
      }
    });
    $("op-include").addEventListener("click", async () => {
      if (busy) return;
      if (await run("/include")) tell("Included in the analysis again.");
    });
    $("op-finish").addEventListener("click", () => {
      const reason = $("op-finish-reason").value.trim();
      $("finish-text").textContent =
        "End this session now" + (reason ? " (" + reason + ")" : "") + "? It takes no more steps.";
      $("finish-confirm").hidden = false;
    });
    $("finish-no").addEventListener("click", () => {
      $("finish-confirm").hidden = true;
    });
    $("finish-yes").addEventListener("click", async () => {
      if (busy) return;
      const reason = $("op-finish-reason").value.trim();
      const r = await run("/finish", reason ? { reason: reason } : {});
      $("finish-confirm").hidden = true;
      if (r) {
        $("op-finish-reason").value = "";
        tell("Session ended: " + r.event.detail.reason + ".");
      }
    });
    $("note-form").addEventListener("submit", async (ev) => {
      ev.preventDefault();
      if (noting) return;
      const input = $("note-text");
      const text = input.value.trim();
      if (!text) return;
      const setNoting = (b) => {
        noting = b;
        $("note-add").disabled = b;
      };
      const reply = await act(setNoting, $("note-message"), () => post(base + "/annotations", { text: text }));
      epoch += 1;
      if (reply === null) return;
      if (input.value.trim() === text) input.value = "";
      operator = reply.operator;
      events.push(reply.event);
      eventsAt = 0;
      drawEvents();
      render();
      say($("note-message"), "Noted at step " + reply.event.step + ".", false);
    });

    return { wipe: wipe, setup: setup, tick: tick, mark: () => epoch };
  }

  // ============================================================= session page
  function sessionPage() {
    const sid = lastSegment();
    $("session-id").textContent = sid;
    document.title = "apomdp · session " + sid;
    const base = "/v1/sessions/" + encodeURIComponent(sid);
    let meta = null; // the latest history reply (without its records)
    let records = [];
    let model = null;
    let modelKey = null;
    let modelAt = 0;
    let drawn = null;
    let studyLine = null; // what the study line shows (rebuilt only when it changes)
    const operator = operatorConsole(base, {
      meta: () => meta,
      last: () => (records.length ? records[records.length - 1] : null),
      labelled: (obs) => labelledState(obs),
    });

    const CARDS = [
      "card-steps", "card-state", "card-action", "card-reward", "card-cumreward", "card-entropy",
      "card-plan-age", "card-policy", "card-top3", "card-value",
    ];

    function wipe() {
      meta = null;
      records = [];
      model = null;
      modelKey = null;
      drawn = null;
      for (const id of ["chart-state", "chart-actions", "chart-entropy", "chart-value", "model-view", "why-chart", "study-line"]) {
        clear($(id));
      }
      clear(document.querySelector("#recent tbody"));
      clear($("model-action"));
      for (const id of [...CARDS, "meta", "model-info", "why-summary", "why-terms"]) {
        $(id).textContent = "";
      }
      $("card-override").hidden = true;
      $("study-line").hidden = true;
      studyLine = null;
      operator.wipe();
      $("content").hidden = true;
      $("missing").hidden = true;
    }

    function level(v, lv) {
      const labels = meta.variables[v].labels;
      return labels ? labels[lv - 1] : String(lv);
    }

    function stateText(obs) {
      return obs.map((lv, v) => meta.variables[v].name + "=" + level(v, lv)).join(", ");
    }

    /** A state by its variables' names and level labels: "satisfaction 2 · distance far". */
    function labelledState(obs) {
      if (!meta || !obs) return "—";
      return obs.map((lv, v) => meta.variables[v].name + " " + level(v, lv)).join(" · ");
    }

    function compactState(obs) {
      return obs.map((lv, v) => level(v, lv)).join("·");
    }

    /**
     * The history up to now. Asks from the step before the last one held: if that one comes
     * back changed (an undo, then a new step; or a session made anew under this id), the
     * steps held are dropped and fetched again.
     */
    async function fetchHistory() {
      for (;;) {
        const last = records.length ? records[records.length - 1] : null;
        const since = last ? last.step - 1 : 0;
        const reply = await api(base + "/history?since=" + since);
        let fresh = reply.records;
        if (last) {
          const head = fresh[0];
          if (!head || head.step !== last.step || head.at !== last.at) {
            records = [];
            continue;
          }
          fresh = fresh.slice(1);
        }
        records = records.concat(fresh);
        if (!fresh.length || records[records.length - 1].step >= reply.steps) return reply;
      }
    }

    async function tick() {
      const at = operator.mark(); // an action answered during this poll outdates its state
      let reply;
      try {
        reply = await fetchHistory();
      } catch (e) {
        if (e instanceof ApiError && e.status === 404) {
          wipe();
          $("missing-message").textContent = e.message;
          $("missing").hidden = false;
          return;
        }
        throw e;
      }
      $("missing").hidden = true;
      const fresh = meta === null;
      meta = reply;
      if (fresh) setupControls();
      const last = records.length ? records[records.length - 1] : null;
      const key = meta.steps + ":" + (last ? last.at : 0); // what the drawing shows
      const now = Date.now();
      if (model === null || (modelKey !== key && now - modelAt >= MODEL_MS)) {
        modelAt = now;
        modelKey = key;
        model = await api(base + "/model");
        drawModel();
      }
      if (drawn !== key) {
        drawn = key;
        $("content").hidden = false;
        drawAll();
      }
      drawStudyLine();
      await operator.tick(meta.operator, at);
    }

    function setupControls() {
      const sel = $("model-action");
      clear(sel);
      meta.actions.forEach((name, a) => sel.appendChild(el("option", { value: String(a) }, name)));
      const big = meta.variables.reduce((n, v) => n * v.levels, 1) > 48;
      $("model-visited").checked = big;
      operator.setup(meta.actions);
    }

    /** The session's place in its study: study, participant, condition, order, progress. */
    function drawStudyLine() {
      const line = $("study-line");
      const op = meta.operator;
      const st = op && op.study;
      line.hidden = !st;
      if (!st) return;
      const shows = JSON.stringify([op, meta.steps]);
      if (shows === studyLine) return; // (a link rebuilt under the pointer would lose a click)
      studyLine = shows;
      clear(line);
      const add = (label, value, cls) => {
        const item = el("span", { class: "item" + (cls ? " " + cls : "") });
        item.appendChild(el("span", { class: "label" }, label));
        if (typeof value === "string") item.appendChild(document.createTextNode(value));
        else item.appendChild(value);
        line.appendChild(item);
      };
      add("study ", link(studyHref(st.study), st.study), "study");
      add("participant ", st.participant, "participant");
      add("condition ", st.condition + " (" + st.position + ")", "condition");
      const progress = op.max_steps === null ? meta.steps + " steps" : meta.steps + " / " + op.max_steps + " steps";
      add("progress ", progress, "progress");
      const active = duration(op.active_seconds) + (op.max_minutes === null ? "" : " / " + duration(op.max_minutes * 60));
      add("active ", active, "active");
    }

    function drawAll() {
      const n = records.length;
      const last = n ? records[n - 1] : null;
      $("card-steps").textContent = String(meta.steps);
      $("card-state").textContent = last ? labelledState(last.observation) : "—";
      $("card-state").setAttribute("title", last ? stateText(last.observation) : "");
      $("card-policy").textContent = String(meta.policy_version);
      $("card-action").textContent = last ? last.action_name : "—";
      $("card-override").hidden = !(last && last.override);
      $("card-reward").textContent = last ? fmt(last.reward) : "—";
      $("card-cumreward").textContent = n ? fmt(meta.cumulative_reward) : "—";
      $("card-entropy").textContent = fmt(meta.mean_entropy, 3);
      $("card-plan-age").textContent = String(meta.plan_age);
      $("card-top3").textContent = pct(meta.top_value_share);
      let cum = 0;
      const cumulative = records.map((r) => (r.value === null ? null : (cum += r.value)));
      $("card-value").textContent = n ? fmt(cum) : "—";
      const vars = meta.variables
        .map((v) => v.name + " (" + (v.labels ? v.labels.join(", ") : "1.." + v.levels) + ")")
        .join(" · ");
      let text = "scenario " + meta.scenario + " · reward " + meta.reward + " · " + vars;
      if (meta.first > 1) text += " · steps before " + meta.first + " are no longer held in memory";
      $("meta").textContent = text;
      const xs = records.map((r) => r.step);
      const domain = n ? [records[0].step, Math.max(records[0].step + 1, last.step)] : [0, 1];
      drawStates(xs, domain);
      drawActions(xs, domain);
      lineChart($("chart-entropy"), xs, records.map((r) => r.mean_entropy), domain, "", "bits");
      lineChart($("chart-value"), xs, cumulative, domain, "value", "Σ V_w(s)");
      drawRecent();
      drawWhy(last);
    }

    // ----------------------------------------------------------- why this action
    function drawWhy(last) {
      const exp = meta.explanation;
      const summary = $("why-summary");
      const box = $("why-chart");
      clear(summary);
      clear(box);
      $("why-terms").textContent = "";
      if (!exp || !last) {
        summary.textContent = "No step yet: the first action is explained once the robot reports a state.";
        summary.className = "why-summary muted";
        return;
      }
      summary.className = "why-summary" + (exp.override ? " override" : "");
      summary.appendChild(document.createTextNode("Step " + last.step + ": "));
      summary.appendChild(el("strong", { class: "taken" }, last.action_name));
      if (exp.override) {
        summary.appendChild(document.createTextNode(" (operator override) · "));
        summary.appendChild(el("span", { id: "why-suggested" }, "policy suggested " + exp.suggested_action_name));
      } else {
        summary.appendChild(document.createTextNode(" · the policy's choice at the belief"));
      }
      valueBars(box, exp.top, last.action, exp.suggested_action);
      let terms =
        "Of the action taken: value impact " + signed(exp.value_impact) + " + information bonus " +
        signed(exp.info_bonus) + " = reward " + fmt(last.reward) + ".";
      if (!exp.top.some((t) => t.action === last.action)) {
        terms += " " + last.action_name + " is not among the " + exp.top.length + " best at the belief.";
      }
      $("why-terms").textContent = terms;
    }

    function signed(v) {
      return (v > 0 ? "+" : "") + fmt(v);
    }

    /** The top actions' values at the belief as bars (best first), the taken one marked. */
    function valueBars(box, top, taken, suggested) {
      if (!top.length) return;
      const rowH = 24;
      const names = top.map((t) => t.action_name);
      const m = { l: marginFor(names), r: 150, t: 4, b: 4 };
      const f = frame(box, m.t + rowH * top.length + m.b);
      const lo = Math.min(0, ...top.map((t) => t.value));
      const hi = Math.max(0, ...top.map((t) => t.value));
      const x = scale(lo, hi === lo ? lo + 1 : hi, m.l, f.width - m.r);
      const best = top[0].value;
      top.forEach((t, i) => {
        const y = m.t + i * rowH;
        const cls = "bar" + (t.action === taken ? " taken" : "") + (t.action === suggested ? " suggested" : "");
        const g = svg("g", { class: "why-row", "data-action": t.action_name });
        g.appendChild(svg("text", { x: m.l - 6, y: y + rowH / 2 + 4, "text-anchor": "end" }, truncate(t.action_name, 22)));
        const x0 = Math.min(x(0), x(t.value));
        g.appendChild(svg("rect", { class: cls, x: x0, y: y + 4, width: Math.max(1, Math.abs(x(t.value) - x(0))), height: rowH - 8, rx: 2 }));
        const delta = i === 0 ? "best" : "Δ " + fmt(t.value - best);
        const note = (t.action === suggested ? " · policy" : "") + (t.action === taken && t.action !== suggested ? " · taken" : "");
        g.appendChild(svg("text", { class: "bar-label", x: f.width - m.r + 8, y: y + rowH / 2 + 4 }, fmt(t.value) + " (" + delta + ")" + note));
        g.appendChild(svg("title", {}, t.action_name + ": " + t.value));
        f.root.appendChild(g);
      });
    }

    /** One lane per variable: its level at each step (labels where the scenario has them). */
    function drawStates(xs, domain) {
      const box = $("chart-state");
      if (!records.length) return emptyChart(box, "No steps yet.");
      const labels = [];
      meta.variables.forEach((v, i) => {
        for (let lv = 1; lv <= v.levels; lv++) labels.push(level(i, lv));
      });
      const laneH = meta.variables.map((v) => Math.min(150, Math.max(46, 15 * v.levels + 14)));
      const gap = 22;
      const height = laneH.reduce((a, b) => a + b, 0) + gap * meta.variables.length + 42;
      const f = frame(box, height);
      const m = { l: marginFor(labels), r: 16 };
      const x = scale(domain[0], domain[1], m.l + PAD, f.width - m.r - PAD);
      const w = f.width - m.l - m.r - 2 * PAD;
      let top = 0;
      meta.variables.forEach((v, vi) => {
        top += gap;
        const h = laneH[vi];
        const y = scale(0.5, v.levels + 0.5, top + h, top);
        const g = svg("g");
        g.appendChild(svg("text", { class: "lane-title", x: m.l, y: top - 6 }, v.name));
        const every = Math.ceil(v.levels / Math.max(1, Math.floor(h / 14)));
        for (let lv = 1; lv <= v.levels; lv++) {
          g.appendChild(svg("line", { class: "gridline", x1: m.l, x2: f.width - m.r, y1: y(lv), y2: y(lv) }));
          if ((lv - 1) % every === 0 || lv === v.levels) {
            const t = svg("text", { x: m.l - 6, y: y(lv) + 4, "text-anchor": "end" }, truncate(level(vi, lv), 22));
            g.appendChild(t);
          }
        }
        g.appendChild(svg("line", { class: "axis-line", x1: m.l, x2: m.l, y1: top, y2: top + h, stroke: "#98a2b3" }));
        const ys = records.map((r) => r.observation[vi]);
        if (dense(ys.length, w)) {
          // more steps than pixels: per column, the share of its steps at each level
          const band = Math.abs(y(1) - y(2)) * 0.8;
          for (const b of buckets(xs, x, m.l + PAD, w, v.levels, (i) => ys[i] - 1)) {
            b.counts.forEach((c, k) => {
              if (!c) return;
              g.appendChild(
                svg("rect", {
                  class: "density state",
                  x: b.x,
                  y: y(k + 1) - band / 2,
                  width: BUCKET,
                  height: band,
                  "fill-opacity": (0.12 + 0.88 * (c / b.total)).toFixed(3),
                })
              );
            });
          }
        } else {
          const keep = decimate(ys, w);
          let d = "";
          keep.forEach((i, j) => {
            const px = x(xs[i]).toFixed(1);
            const py = y(ys[i]).toFixed(1);
            d += j ? "H" + px + "V" + py : "M" + px + " " + py;
          });
          if (keep.length === 1) d += "h2";
          g.appendChild(svg("path", { class: "series state", d: d }));
        }
        if (records.length <= 60) {
          records.forEach((r, i) => {
            const c = svg("circle", { class: "dot", cx: x(xs[i]), cy: y(ys[i]), r: 2.6 });
            c.appendChild(svg("title", {}, "step " + r.step + ": " + v.name + " = " + level(vi, ys[i])));
            g.appendChild(c);
          });
        }
        f.root.appendChild(g);
        top += h;
      });
      xAxis(f.root, x, domain, top + 6, m.l, f.width - m.r);
    }

    /** A row per action: a mark at each step it was taken, and how often on the right. */
    function drawActions(xs, domain) {
      const box = $("chart-actions");
      if (!records.length) return emptyChart(box, "No steps yet.");
      const names = meta.actions;
      const rowH = names.length > 16 ? 12 : 20;
      const m = { l: marginFor(names), r: 64, t: 6, b: 40 };
      const height = m.t + rowH * names.length + m.b;
      const f = frame(box, height);
      const x = scale(domain[0], domain[1], m.l + PAD, f.width - m.r - PAD);
      const w = f.width - m.l - m.r - 2 * PAD;
      const yc = (a) => m.t + rowH * a + rowH / 2;
      const counts = names.map(() => 0);
      for (const r of records) counts[r.action] += 1;
      names.forEach((name, a) => {
        f.root.appendChild(svg("line", { class: "gridline", x1: m.l, x2: f.width - m.r, y1: yc(a), y2: yc(a) }));
        f.root.appendChild(svg("text", { x: m.l - 6, y: yc(a) + 4, "text-anchor": "end" }, truncate(name, 22)));
        f.root.appendChild(svg("text", { class: "count", x: f.width - m.r + 8, y: yc(a) + 4 }, "×" + counts[a]));
      });
      const span = Math.max(1, domain[1] - domain[0]);
      const cellW = Math.max(2, Math.min(10, (w / (span + 1)) * 0.8));
      const seen = new Set();
      const markH = Math.max(4, rowH - 6);
      if (dense(records.length, w)) {
        // more steps than pixels: per column, the share of its steps that took each action
        for (const b of buckets(xs, x, m.l + PAD, w, names.length, (i) => records[i].action)) {
          b.counts.forEach((c, a) => {
            if (!c) return;
            f.root.appendChild(
              svg("rect", {
                class: "density",
                x: b.x,
                y: yc(a) - markH / 2,
                width: BUCKET,
                height: markH,
                "fill-opacity": (0.12 + 0.88 * (c / b.total)).toFixed(3),
              })
            );
          });
        }
      } else {
        records.forEach((r, i) => {
          const px = Math.round(x(xs[i]));
          const key = px + ":" + r.action;
          if (seen.has(key)) return;
          seen.add(key);
          const mark = svg("rect", {
            class: "mark",
            x: px - cellW / 2,
            y: yc(r.action) - markH / 2,
            width: cellW,
            height: markH,
            rx: 1,
          });
          mark.appendChild(svg("title", {}, "step " + r.step + ": " + r.action_name));
          f.root.appendChild(mark);
        });
      }
      f.root.appendChild(svg("line", { class: "axis-line", x1: m.l, x2: m.l, y1: m.t, y2: height - m.b, stroke: "#98a2b3" }));
      xAxis(f.root, x, domain, height - m.b, m.l, f.width - m.r);
    }

    function drawRecent() {
      const body = document.querySelector("#recent tbody");
      clear(body);
      const rows = records.slice(-10).reverse();
      for (const r of rows) {
        const tr = el("tr", { "data-step": String(r.step) });
        tr.appendChild(el("td", { class: "num step" }, r.step));
        tr.appendChild(el("td", { class: "time" }, clock(r.at)));
        tr.appendChild(el("td", { class: "state" }, stateText(r.observation)));
        const action = el("td", { class: "action" }, r.action_name);
        if (r.override) {
          tr.classList.add("override");
          action.appendChild(document.createTextNode(" "));
          action.appendChild(pill("override"));
        }
        tr.appendChild(action);
        tr.appendChild(el("td", { class: "num" }, fmt(r.reward)));
        tr.appendChild(el("td", { class: "num" }, fmt(r.value)));
        tr.appendChild(el("td", { class: "num" }, fmt(r.mean_entropy, 3)));
        tr.appendChild(el("td", { class: "num" }, r.policy_version));
        body.appendChild(tr);
      }
      if (!rows.length) {
        const tr = el("tr");
        tr.appendChild(el("td", { colspan: "8", class: "muted" }, "No steps yet."));
        body.appendChild(tr);
      }
    }

    // ------------------------------------------------------------ model heatmap
    function color(p) {
      const t = Math.max(0, Math.min(1, p)) * (RAMP.length - 1);
      const i = Math.min(RAMP.length - 2, Math.floor(t));
      const u = t - i;
      const a = parseInt(RAMP[i].slice(1), 16);
      const b = parseInt(RAMP[i + 1].slice(1), 16);
      const mix = (sh) => Math.round(((a >> sh) & 255) * (1 - u) + ((b >> sh) & 255) * u);
      return "rgb(" + mix(16) + "," + mix(8) + "," + mix(0) + ")";
    }

    function stateOf(index) {
      const out = new Array(meta.variables.length);
      for (let v = meta.variables.length - 1; v >= 0; v--) {
        const n = meta.variables[v].levels;
        out[v] = (index % n) + 1;
        index = Math.floor(index / n);
      }
      return out;
    }

    function legend(box, what) {
      const lg = el("div", { class: "legend" });
      lg.appendChild(el("span", {}, "0"));
      lg.appendChild(el("span", { class: "ramp" }));
      lg.appendChild(el("span", {}, "1"));
      lg.appendChild(el("span", {}, what));
      lg.appendChild(el("span", { class: "unseen" }));
      lg.appendChild(el("span", {}, "not tried yet"));
      box.appendChild(lg);
    }

    /**
     * A heatmap on a canvas: rows[i] x cols[j], value(i, j) = [count, row total] or null.
     * rowLabels/colLabels: axis texts; tip(i, j): the tooltip text.
     */
    function heatmap(box, rowLabels, colLabels, value, tip, maxPx, rowTitle, colTitle) {
      const nr = rowLabels.length;
      const nc = colLabels.length;
      const cell = Math.max(1, Math.min(28, Math.floor(maxPx / Math.max(nr, nc))));
      const showLabels = cell >= 9;
      const font = "11px system-ui, sans-serif";
      const probe = document.createElement("canvas").getContext("2d");
      probe.font = font;
      const widest = (ls) => ls.reduce((m, s) => Math.max(m, probe.measureText(s).width), 0);
      const left = Math.ceil(widest(rowLabels)) + 10 + 18;
      const top = Math.ceil(widest(colLabels)) + 10 + 18;
      const w = left + nc * cell + 8;
      const h = top + nr * cell + 8;
      const dpr = window.devicePixelRatio || 1;
      const cv = document.createElement("canvas");
      cv.width = Math.ceil(w * dpr);
      cv.height = Math.ceil(h * dpr);
      cv.style.width = w + "px";
      cv.style.height = h + "px";
      const g = cv.getContext("2d");
      g.scale(dpr, dpr);
      g.font = font;
      g.fillStyle = "#475467";
      g.textBaseline = "middle";
      for (let i = 0; i < nr; i++) {
        const row = [];
        let seen = false;
        for (let j = 0; j < nc; j++) {
          const v = value(i, j);
          row.push(v);
          if (v !== null) seen = true;
        }
        for (let j = 0; j < nc; j++) {
          const v = row[j];
          g.fillStyle = !seen ? UNSEEN : v === null ? "#ffffff" : color(v[0] / v[1]);
          g.fillRect(left + j * cell, top + i * cell, cell, cell);
          if (v !== null && cell >= 22) {
            g.fillStyle = v[0] / v[1] > 0.55 ? "#ffffff" : "#1d2430";
            g.textAlign = "center";
            g.fillText(fmt(v[0], 1).replace(/\.0$/, ""), left + j * cell + cell / 2, top + i * cell + cell / 2);
          }
        }
      }
      if (cell >= 5) {
        g.strokeStyle = "rgba(29,36,48,0.08)";
        g.lineWidth = 1;
        for (let i = 0; i <= nr; i++) {
          g.beginPath();
          g.moveTo(left, top + i * cell + 0.5);
          g.lineTo(left + nc * cell, top + i * cell + 0.5);
          g.stroke();
        }
        for (let j = 0; j <= nc; j++) {
          g.beginPath();
          g.moveTo(left + j * cell + 0.5, top);
          g.lineTo(left + j * cell + 0.5, top + nr * cell);
          g.stroke();
        }
      }
      g.strokeStyle = "#98a2b3";
      g.strokeRect(left - 0.5, top - 0.5, nc * cell + 1, nr * cell + 1);
      g.fillStyle = "#475467";
      if (showLabels) {
        g.textAlign = "right";
        rowLabels.forEach((s, i) => g.fillText(s, left - 6, top + i * cell + cell / 2));
        g.save();
        colLabels.forEach((s, j) => {
          g.save();
          g.translate(left + j * cell + cell / 2, top - 6);
          g.rotate(-Math.PI / 2);
          g.textAlign = "left";
          g.fillText(s, 0, 0);
          g.restore();
        });
        g.restore();
      } else {
        // too small for every label: every k-th one, with a tick mark
        const every = Math.ceil(14 / cell);
        g.strokeStyle = "#98a2b3";
        g.textAlign = "right";
        for (let i = 0; i < nr; i += every) {
          const yy = top + i * cell + cell / 2;
          g.fillText(rowLabels[i], left - 6, yy);
          g.beginPath();
          g.moveTo(left - 4, yy);
          g.lineTo(left, yy);
          g.stroke();
        }
        for (let j = 0; j < nc; j += every) {
          const xx = left + j * cell + cell / 2;
          g.save();
          g.translate(xx, top - 6);
          g.rotate(-Math.PI / 2);
          g.textAlign = "left";
          g.fillText(colLabels[j], 0, 0);
          g.restore();
          g.beginPath();
          g.moveTo(xx, top - 4);
          g.lineTo(xx, top);
          g.stroke();
        }
      }
      g.fillStyle = "#667085";
      g.textAlign = "left";
      g.fillText(colTitle + " →", left, 9);
      g.save();
      g.translate(9, top);
      g.rotate(Math.PI / 2);
      g.fillText(rowTitle + " →", 0, 0);
      g.restore();
      const tipBox = $("tooltip");
      cv.addEventListener("mousemove", (ev) => {
        const rect = cv.getBoundingClientRect();
        const j = Math.floor((ev.clientX - rect.left - left) / cell);
        const i = Math.floor((ev.clientY - rect.top - top) / cell);
        if (i < 0 || j < 0 || i >= nr || j >= nc) {
          tipBox.hidden = true;
          return;
        }
        tipBox.textContent = tip(i, j);
        tipBox.style.left = ev.clientX + 14 + "px";
        tipBox.style.top = ev.clientY + 14 + "px";
        tipBox.hidden = false;
      });
      cv.addEventListener("mouseleave", () => {
        tipBox.hidden = true;
      });
      box.appendChild(cv);
    }

    function drawModel() {
      const box = $("model-view");
      clear(box);
      if (!model || !meta) return;
      const a = Number($("model-action").value || 0);
      const maxPx = Math.max(320, Math.min(1000, (box.clientWidth || 760) - 200));
      if (model.factors && model.factors.length) {
        $("visited-control").hidden = true;
        drawFactored(box, a, maxPx);
        return;
      }
      $("visited-control").hidden = false;
      const S = model.n_states;
      const rows = new Map(); // state -> Map(next -> count)
      const used = new Set();
      let n = 0;
      for (const [ca, s, s2, c] of model.cells) {
        used.add(s);
        used.add(s2);
        if (ca !== a) continue;
        n += c;
        if (!rows.has(s)) rows.set(s, new Map());
        rows.get(s).set(s2, c);
      }
      const visitedOnly = $("model-visited").checked || S > 4096;
      $("model-visited").checked = visitedOnly;
      const states = visitedOnly ? Array.from(used).sort((p, q) => p - q) : Array.from({ length: S }, (_, i) => i);
      const info =
        "flat model: " + S + " states · " + model.samples + " transitions learned · " +
        fmt(n, 1).replace(/\.0$/, "") + " with this action · prior " + model.prior + " per cell not drawn";
      $("model-info").textContent = info;
      if (!states.length) {
        box.appendChild(el("div", { class: "empty" }, "No transitions learned yet."));
        return;
      }
      const totals = new Map();
      for (const [s, row] of rows) {
        let t = 0;
        for (const c of row.values()) t += c;
        totals.set(s, t);
      }
      const obs = states.map(stateOf);
      const labels = obs.map(compactState);
      box.appendChild(
        el(
          "p",
          { class: "note" },
          "Rows: current state s; columns: next state s′ (" +
            meta.variables.map((v) => v.name).join("·") +
            "). Colour: share of the transitions observed from s under this action that went to s′" +
            (visitedOnly ? "; only states seen in some transition are shown." : ".")
        )
      );
      heatmap(
        box,
        labels,
        labels,
        (i, j) => {
          const row = rows.get(states[i]);
          if (!row) return null;
          const c = row.get(states[j]);
          return c === undefined ? null : [c, totals.get(states[i])];
        },
        (i, j) => {
          const row = rows.get(states[i]);
          const c = row ? row.get(states[j]) || 0 : 0;
          const t = row ? totals.get(states[i]) : 0;
          return (
            "s = " + stateText(obs[i]) + "\n→ s′ = " + stateText(obs[j]) + "\n" +
            (t ? fmt(c, 1).replace(/\.0$/, "") + " of " + fmt(t, 1).replace(/\.0$/, "") + " (" + pct(c / t) + ")" : "never tried from s")
          );
        },
        maxPx,
        "current state s",
        "next state s′"
      );
      legend(box, "share of the row's transitions");
    }

    function drawFactored(box, a, maxPx) {
      const byName = new Map(meta.variables.map((v, i) => [v.name, i]));
      $("model-info").textContent =
        "factored model: " + model.samples + " transitions learned · one table per variable";
      box.appendChild(
        el(
          "p",
          { class: "note" },
          "This session learns a factored model: each variable's next level is learned from " +
            "the current levels of its parent variables only. Per variable, rows are the parents' " +
            "levels, columns the variable's next level; colour: share of the row's count."
        )
      );
      for (const f of model.factors) {
        const vi = byName.get(f.variable);
        const table = f.counts[a] || [];
        const pidx = f.parents.map((p) => byName.get(p));
        const rowLabels = table.map((_, c) => {
          const lv = [];
          let rest = c;
          for (let k = pidx.length - 1; k >= 0; k--) {
            const n = meta.variables[pidx[k]].levels;
            lv[k] = (rest % n) + 1;
            rest = Math.floor(rest / n);
          }
          return lv.map((l, k) => level(pidx[k], l)).join("·");
        });
        const colLabels = [];
        for (let lv = 1; lv <= meta.variables[vi].levels; lv++) colLabels.push(level(vi, lv));
        const wrap = el("div", { class: "factor" });
        wrap.appendChild(el("h3", {}, f.variable + " ← " + f.parents.join(", ")));
        const tot = table.map((row) => row.reduce((s, c) => s + c, 0));
        heatmap(
          wrap,
          rowLabels,
          colLabels,
          (i, j) => (tot[i] > 0 && table[i][j] > 0 ? [table[i][j], tot[i]] : null),
          (i, j) =>
            f.parents.join("·") + " = " + rowLabels[i] + " → " + f.variable + " = " + colLabels[j] +
            ": " + (tot[i] > 0 ? fmt(table[i][j]) + " of " + fmt(tot[i]) + " (" + pct(table[i][j] / tot[i]) + ")" : "never tried"),
          Math.min(maxPx, 420),
          f.parents.join("·"),
          f.variable + " next"
        );
        box.appendChild(wrap);
      }
      legend(box, "share of the row's count");
    }

    $("model-action").addEventListener("change", drawModel);
    $("model-visited").addEventListener("change", drawModel);
    let resizing = null;
    window.addEventListener("resize", () => {
      if (resizing !== null) window.clearTimeout(resizing);
      resizing = window.setTimeout(() => {
        resizing = null;
        if (meta) {
          drawAll();
          drawModel();
        }
      }, 150);
    });

    return { tick: tick, wipe: wipe };
  }

  const PAGES = { sessions: sessionsPage, session: sessionPage, studies: studiesPage, study: studyPage };
  fillNav();
  startPage((PAGES[PAGE] || sessionsPage)());
})();

// The ground station's page helpers, run once per browser tab (gcs/ui/_page.py injects it).
//
// 1. Exact values. Every field and slider the UI wants committed sits alone in a viser
//    form; the server acts only on the form's submit. This script submits it on Enter, on
//    leaving the field (blur) and on releasing a slider, never per keystroke. The submit
//    waits COMMIT_DELAY_MS because viser's client sends at most one message per 50 ms and
//    keeps only the newest: a submit sent at once could replace the last keystroke's value.
//    Past 50 ms the value has left (its throttle timer expires first: timers run in expiry
//    order); the submit then goes at once, or at the end of the value's own 50 ms window,
//    after it. 60 ms, not the 120 ms this was: release to applied is 60 ms shorter.
// 2. Nothing covers E-STOP: viser's "Software WebGL rendering detected" notice is closed
//    as soon as it appears (once per tab), and the page remembers that it saw it.
(function () {
  "use strict";
  if (window.__gcsPage) return;
  window.__gcsPage = true;
  var COMMIT_DELAY_MS = 60;
  var timers = new WeakMap();
  var focusValue = new WeakMap();

  function formOf(el) {
    return el && el.closest ? el.closest("form") : null;
  }
  function isField(el) {
    return !!el && el.tagName === "INPUT" && el.type !== "hidden" && el.type !== "file";
  }
  function commitSoon(form) {
    if (!form) return;
    clearTimeout(timers.get(form));
    timers.set(
      form,
      setTimeout(function () {
        if (form.isConnected) form.requestSubmit();
      }, COMMIT_DELAY_MS)
    );
  }
  function outOfRange(field, form) {
    // A slider's number box: Mantine clamps a value past the slider's end on blur, which
    // would send the end instead of what was typed; the server refuses what was typed.
    var thumb = form.querySelector("[role=slider]");
    if (!thumb) return false;
    var v = parseFloat(field.value);
    var lo = parseFloat(thumb.getAttribute("aria-valuemin"));
    var hi = parseFloat(thumb.getAttribute("aria-valuemax"));
    return isFinite(v) && isFinite(lo) && isFinite(hi) && (v < lo || v > hi);
  }

  document.addEventListener(
    "focusin",
    function (e) {
      if (isField(e.target)) focusValue.set(e.target, e.target.value);
    },
    true
  );
  document.addEventListener(
    "keydown",
    function (e) {
      var form = formOf(e.target);
      if (e.key !== "Enter" || !isField(e.target) || !form) return;
      e.preventDefault(); // no implicit submit now: it would overtake the last keystroke
      e.stopPropagation();
      focusValue.set(e.target, e.target.value);
      commitSoon(form);
    },
    true
  );
  document.addEventListener(
    "focusout",
    function (e) {
      var field = e.target;
      var form = formOf(field);
      if (!isField(field) || !form || focusValue.get(field) === field.value) return;
      if (outOfRange(field, form)) e.stopPropagation();
      focusValue.set(field, field.value);
      commitSoon(form);
    },
    true
  );
  var dragged = null;
  document.addEventListener(
    "pointerdown",
    function (e) {
      var slider = e.target.closest ? e.target.closest(".mantine-Slider-root") : null;
      dragged = slider ? formOf(slider) : null;
    },
    true
  );
  document.addEventListener(
    "pointerup",
    function () {
      if (dragged) commitSoon(dragged);
      dragged = null;
    },
    true
  );
  document.addEventListener(
    "keyup",
    function (e) {
      var t = e.target;
      if (t && t.getAttribute && t.getAttribute("role") === "slider") commitSoon(formOf(t));
    },
    true
  );

  function closeWebglNotice() {
    var notice = document.getElementById("webgl-software-rendering");
    if (!notice) return false;
    window.__gcsSoftwareWebgl = true;
    var button = notice.querySelector("button");
    if (button) button.click();
    notice.style.display = "none";
    document.documentElement.setAttribute("data-gcs-software-webgl", "1");
    return true;
  }
  // Polled, not observed: viser rewrites the DOM dozens of times a second (plots), and a
  // MutationObserver would run on every one of those batches.
  var polls = 0;
  var poller = setInterval(function () {
    polls += 1;
    if (closeWebglNotice() || polls > 120) clearInterval(poller);
  }, 500);
})();

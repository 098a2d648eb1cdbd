"""The report's summary: the best strategy per criterion, and the recommendation.

Rules (stated on the page as well):

* only healthy runs compete (:mod:`throttlectl.studies.ranking`: an unhealthy run is never best);
* with a response-time limit (``--max-response-time``), only strategies whose response time is
  defined and within it compete;
* **comfort**: the lowest comfort score (default
  :data:`throttlectl.studies.families.DEFAULT_COMFORT`, the residual vibration) on the plant's
  own torque path;
* **response**: the shortest response time among the strategies that are more comfortable than
  no filter at all (else ``none`` would win it by doing nothing);
* **robustness**: over the robustness study's varied plants, the fewest unhealthy runs, then the
  lowest 95th percentile of the comfort score;
* the recommendation is the comfort winner; when it is not also the robustness winner the page
  says so and names the robust alternative.
"""

from __future__ import annotations

import math

from throttlectl.reporting.labels import name_of, unit_of


def _value(res, key) -> float:
    v = res.scores.get(key, math.nan)
    return math.nan if v is None else float(v)


def _eligible(names, results, max_response_time_s):
    out = []
    for n, r in zip(names, results):
        if not r.healthy:
            continue
        t = _value(r, "response_time_s")
        if max_response_time_s is not None and not (t <= max_response_time_s):
            continue
        out.append((n, r))
    return out


def recommend(names, results, comfort: str, max_response_time_s: float | None = None,
              robustness=None) -> dict:
    """The summary's data: ``criteria`` (rows: criterion, winner, value, rule), ``recommended``
    (name or None), ``text`` (one paragraph) and ``excluded`` (strategies left out and why)."""
    excluded = []
    for n, r in zip(names, results):
        if not r.healthy:
            excluded.append((n, "unhealthy run: " + r.health.summary()))
        elif max_response_time_s is not None:
            t = _value(r, "response_time_s")
            if not (t <= max_response_time_s):
                excluded.append((n, f"response time {t:.3g} s above the limit "
                                    f"{max_response_time_s:g} s" if t == t
                                 else "no response time"))
    pool = _eligible(names, results, max_response_time_s)
    comfort_best = min((p for p in pool if _value(p[1], comfort) == _value(p[1], comfort)),
                       key=lambda p: _value(p[1], comfort), default=None)
    base = dict(zip(names, results)).get("none")
    base_comfort = _value(base, comfort) if base is not None and base.healthy else math.inf
    quick = [p for p in pool if p[0] != "none" and _value(p[1], comfort) < base_comfort
             and _value(p[1], "response_time_s") == _value(p[1], "response_time_s")]
    response_best = min(quick, key=lambda p: _value(p[1], "response_time_s"), default=None)
    criteria = [
        {"criterion": "Comfort", "winner": comfort_best[0] if comfort_best else None,
         "value": _fmt(comfort_best, comfort),
         "rule": f"lowest {_lower(name_of(comfort))}"},
        {"criterion": "Response", "winner": response_best[0] if response_best else None,
         "value": _fmt(response_best, "response_time_s"),
         "rule": "shortest response time among the strategies more comfortable than none"},
    ]
    robust_best = None
    if robustness is not None:
        allowed = {n for n, _ in pool}
        entries = [e for e in robustness.results if e["controller"] in allowed
                   and e["scores"].get(comfort, {}).get("p95") is not None]
        if entries:
            robust_best = min(entries, key=lambda e: (e["unhealthy_fraction"] or 0.0,
                                                      e["scores"][comfort]["p95"]))
        criteria.append({
            "criterion": "Robustness", "winner": robust_best["controller"] if robust_best else None,
            "value": (f"p95 {robust_best['scores'][comfort]['p95']:.3g} {unit_of(comfort)}, "
                      f"{100 * (robust_best['unhealthy_fraction'] or 0):.0f} % unhealthy"
                      if robust_best else "n/a"),
            "rule": (f"fewest unhealthy runs, then lowest 95th percentile of "
                     f"{_lower(name_of(comfort))} over "
                     f"{robustness.metadata.get('samples')} varied plants")})
    recommended = comfort_best[0] if comfort_best else None
    if recommended is None:
        text = ("No strategy qualifies (healthy and within the response-time limit): nothing is "
                "recommended; see the ranked comparison for why each run is left out.")
    else:
        text = (f"Recommended: {recommended}, the most comfortable healthy strategy"
                + (f" within the response-time limit of {max_response_time_s:g} s"
                   if max_response_time_s is not None else "")
                + f" ({_lower(name_of(comfort))} {_fmt(comfort_best, comfort)}, response time "
                  f"{_fmt(comfort_best, 'response_time_s')}).")
        if robust_best is not None and robust_best["controller"] != recommended:
            text += (f" On the varied plants {robust_best['controller']} holds up better; "
                     "prefer it where the car's parameters are uncertain.")
        elif robust_best is not None:
            text += " It is also the most robust over the varied plants."
    return {"criteria": criteria, "recommended": recommended, "text": text,
            "excluded": excluded}


def _lower(text: str) -> str:
    """First letter in lower case (``"Residual vibration (Wd ...)"`` inside a sentence)."""
    return text[:1].lower() + text[1:]


def _fmt(pair, key) -> str:
    if pair is None:
        return "n/a"
    v = _value(pair[1], key)
    return "n/a" if v != v else f"{v:.3g} {unit_of(key)}"

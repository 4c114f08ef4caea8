#!/usr/bin/env python3
"""Checks a culdesac /metrics exposition with the Prometheus client's parser.

    scripts/check_metrics.py URL [--after-work]

Fetches URL (a /metrics endpoint), requires the Prometheus text format 0.0.4
content type, parses the body with prometheus_client's own text parser
(text_string_to_metric_families: what a Python scraper would use), and
requires every family culdesac documents, with its type. With --after-work
it also requires that the server has answered a POST /v1/episodes with 202
and simulated episode steps (run it after a client did some work).

Exits 1 with a message naming what is wrong. Needs prometheus_client
(pinned in scripts/requirements-metrics.txt).
"""

import math
import sys
import urllib.request

from prometheus_client.parser import text_string_to_metric_families

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"

# Family name as the parser reports it (counters lose `_total`) -> type.
REQUIRED = {
    "culdesac_http_requests": "counter",
    "culdesac_http_request_duration_seconds": "histogram",
    "culdesac_jobs": "gauge",
    "culdesac_simulated_steps": "counter",
    "culdesac_tuning_evaluations": "counter",
    "culdesac_work_chunks": "counter",
    "culdesac_admissions_refused": "counter",
    "culdesac_db_wait_seconds": "histogram",
    "culdesac_build_info": "gauge",
    "culdesac_uptime_seconds": "gauge",
}


def fail(url, message):
    print(f"check_metrics: {url}: {message}", file=sys.stderr)
    sys.exit(1)


def check_histogram(url, family):
    series = {}
    for s in family.samples:
        labels = {k: v for k, v in s.labels.items() if k != "le"}
        key = tuple(sorted(labels.items()))
        entry = series.setdefault(key, {"buckets": [], "count": None})
        if s.name.endswith("_bucket"):
            entry["buckets"].append((float(s.labels["le"]), s.value))
        elif s.name.endswith("_count"):
            entry["count"] = s.value
    for key, entry in series.items():
        buckets = entry["buckets"]
        if not buckets or not math.isinf(buckets[-1][0]):
            fail(url, f"{family.name}{dict(key)}: the last bucket is not le=+Inf")
        for (le1, c1), (le2, c2) in zip(buckets, buckets[1:]):
            if not (le1 < le2 and c1 <= c2):
                fail(url, f"{family.name}{dict(key)}: buckets not cumulative in increasing le")
        if entry["count"] != buckets[-1][1]:
            fail(url, f"{family.name}{dict(key)}: _count {entry['count']} != +Inf bucket {buckets[-1][1]}")


def main(argv):
    if len(argv) not in (2, 3) or (len(argv) == 3 and argv[2] != "--after-work"):
        print(__doc__, file=sys.stderr)
        return 2
    url = argv[1]
    try:
        with urllib.request.urlopen(url, timeout=30) as response:
            content_type = response.headers.get("Content-Type")
            text = response.read().decode("utf-8")
    except Exception as e:  # noqa: BLE001 - any failure to fetch is the message
        fail(url, f"cannot fetch: {e}")
    if content_type != CONTENT_TYPE:
        fail(url, f"Content-Type is {content_type!r}, not {CONTENT_TYPE!r}")
    try:
        families = {f.name: f for f in text_string_to_metric_families(text)}
    except Exception as e:  # noqa: BLE001 - the parser raises ValueError and others
        fail(url, f"the Prometheus text parser rejects the exposition: {e}")
    for name, kind in REQUIRED.items():
        if name not in families:
            fail(url, f"family {name} is missing (found: {', '.join(sorted(families))})")
        if families[name].type != kind:
            fail(url, f"family {name} is a {families[name].type}, not a {kind}")
    for family in families.values():
        if family.type == "histogram":
            check_histogram(url, family)
    if len(argv) == 3:
        def value(family, name, **labels):
            return sum(s.value for s in families[family].samples
                       if s.name == name and all(s.labels.get(k) == v for k, v in labels.items()))
        posted = value("culdesac_http_requests", "culdesac_http_requests_total",
                       route="/v1/episodes", method="POST", status="202")
        if posted < 1:
            fail(url, "no POST /v1/episodes answered 202 was counted")
        steps = value("culdesac_simulated_steps", "culdesac_simulated_steps_total", kind="episode")
        if steps <= 0:
            fail(url, "no simulated episode steps were counted")
    samples = sum(len(f.samples) for f in families.values())
    print(f"check_metrics: {url}: {len(families)} families, {samples} samples parsed, all required present")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

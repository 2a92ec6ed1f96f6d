#!/usr/bin/env python3
"""Reads a job's cases table back as a user would (issue 20) and checks it against the JSON
API: the CSV with Python's `csv` module, the Parquet with `pyarrow`.

    check_cases.py CASES.json CASES.csv CASES.parquet

CASES.json is the body of `GET /v1/jobs/{id}/cases`. Exits non-zero naming the first
mismatch; exits 3 when pyarrow is missing (CI installs it with pip).
"""
import csv
import json
import math
import sys


def fail(msg):
    print(f"check_cases: {msg}", file=sys.stderr)
    sys.exit(1)


def close(a, b):
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)


def num(s):
    return None if s == "" else float(s)


def main(json_path, csv_path, parquet_path):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        print("check_cases: pyarrow is missing (pip install pyarrow)", file=sys.stderr)
        sys.exit(3)
    api = json.load(open(json_path))["cases"]
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if len(rows) != len(api):
        fail(f"{len(rows)} CSV rows, {len(api)} cases in the API")
    by_id = {r["case_id"]: r for r in rows}
    table = pq.read_table(parquet_path)
    pa = table.to_pylist()
    if len(pa) != len(api):
        fail(f"{len(pa)} Parquet rows, {len(api)} cases in the API")
    schema = {f.name: str(f.type) for f in table.schema}
    for name, want in [("case_id", "string"), ("ord", "int64"), ("refined", "bool"),
                       ("mass_flow_g_s", "double"), ("a0_se_cm2_s", "double"),
                       ("mu_g", "double"), ("seed", "int64"), ("preset", "string")]:
        if schema.get(name) != want:
            fail(f"Parquet column {name} is {schema.get(name)}, not {want}")
    if list(schema) != list(rows[0].keys()):
        fail("the Parquet columns are not the CSV's, in order")
    pa_by_id = {r["case_id"]: r for r in pa}
    checked = 0
    for c in api:
        r = by_id.get(c["case_id"]) or fail(f"case {c['case_id']} not in the CSV")
        p = pa_by_id.get(c["case_id"]) or fail(f"case {c['case_id']} not in the Parquet")
        if r["state"] != c["state"] or p["state"] != c["state"]:
            fail(f"state of {c['case_id']}: {r['state']} / {p['state']} vs {c['state']}")
        if int(r["ord"]) != c["ord"] or p["ord"] != c["ord"]:
            fail(f"ord of {c['case_id']}")
        if int(r["attempts"]) != c["attempts"] or p["attempts"] != c["attempts"]:
            fail(f"attempts of {c['case_id']}")
        for col, key in [("mass_flow_g_s", "mass_flow_g_s"), ("mass_flow_se_g_s", "mass_flow_se_g_s"),
                         ("wall_time_s", "wall_time_s"), ("a0_cm2_s", "a0"), ("a1_cm_s", "a1"),
                         ("b0", "b0"), ("b1_per_cm", "b1")]:
            want = c[key]
            if not close(num(r[col]), want) or not close(p[col], want):
                fail(f"{col} of {c['case_id']}: csv {r[col]!r} parquet {p[col]!r} api {want!r}")
            checked += 1
        for axis, want in c["params"].items():
            if not close(num(r[axis]), float(want)) or not close(p[axis], float(want)):
                fail(f"{axis} of {c['case_id']}: {r[axis]!r} vs {want!r}")
            checked += 1
        for key in ["vr_rmse_cm_s", "chi2_per_dof", "mass_flow_rel_err", "score"]:
            want = c["objectives"].get(key) if c["objectives"] else None
            if not close(num(r[key]), want) or not close(p[key], want):
                fail(f"{key} of {c['case_id']}: {r[key]!r} vs {want!r}")
            checked += 1
        wt = c["objectives"].get("within_tolerance") if c["objectives"] else None
        if (r["within_tolerance"] or None) != (None if wt is None else str(wt).lower()) \
                or p["within_tolerance"] != wt:
            fail(f"within_tolerance of {c['case_id']}")
        if c["state"] == "done" and c["a0"] is not None:
            for col in ["a0_se_cm2_s", "a1_se_cm_s", "b0_se", "b1_se_per_cm"]:
                if not (num(r[col]) or 0) > 0:
                    fail(f"{col} of {c['case_id']} is {r[col]!r}, not a positive SE")
    print(f"check_cases: {len(api)} cases, {len(schema)} columns, {checked} values equal in "
          f"the CSV, the Parquet and the JSON API")


if __name__ == "__main__":
    main(*sys.argv[1:4])
